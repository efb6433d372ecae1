"""Tools around a running or recorded robot: record and replay (MCAP), the ROS 2 export, the Foxglove
views (live and layout), the body conformance suite and the message fuzzer.
"""
