"""``teseo export``: a recording in another tool's format.

    teseo export ros2 RECORDING.mcap OUT_DIR     a ROS 2 bag (MCAP storage, CDR), teseo.tools.ros2_export

The logic lives in :mod:`teseo.tools.ros2_export`; this module declares the flags and reports (docs/recording.md).
"""

from __future__ import annotations

import argparse
import sys


def add_parser(sub) -> None:
    p = sub.add_parser("export", help="convert a recording for other tools (ros2: a ROS 2 bag)",
                       description="Convert an MCAP recording of teseo run --record / teseo record for other "
                                   "tools (docs/recording.md).")
    formats = p.add_subparsers(dest="format", metavar="FORMAT", required=True)
    ros2 = formats.add_parser(
        "ros2", help="a ROS 2 bag (MCAP storage, CDR) with standard messages",
        description="Write a ROS 2 bag (rosbag2, MCAP storage, CDR) with sensor_msgs/LaserScan (sonar, ir), "
                    "nav_msgs/Odometry (dead reckoning), geometry_msgs/PoseStamped (the truth), tf2_msgs/TFMessage "
                    "(world -> odom -> base_link -> turret) and std_msgs/String (JSON) for the other topics; SI "
                    "units and radians, REP 103/105 frames. Needs no ROS install (rosbags).")
    ros2.add_argument("recording", metavar="RECORDING", help="an MCAP file of teseo run --record or teseo record")
    ros2.add_argument("out", metavar="OUT_DIR", help="the bag's folder (must not exist)")
    ros2.set_defaults(func=cmd_export_ros2)


def cmd_export_ros2(args: argparse.Namespace) -> int:
    from teseo.tools.ros2_export import ExportError, export_ros2

    try:
        counts = export_ros2(args.recording, args.out)
    except ExportError as exc:
        print(f"teseo export ros2: error: {exc}", file=sys.stderr)
        return 2
    print(f"{sum(counts.values())} messages on {len(counts)} topics in {args.out}", flush=True)
    for topic, count in sorted(counts.items()):
        print(f"  {count:>7}  {topic}", flush=True)
    return 0
