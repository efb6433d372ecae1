"""A recording as a ROS 2 bag (MCAP storage, CDR), with standard messages, written with ``rosbags``.

``teseo export ros2 RECORDING.mcap OUT_DIR`` (docs/recording.md). The msgpack channels are read back
(``teseo.tools.playback.read_recording``) and, per robot ``r``:

============================  ==============================  ===========================================
topic                         type                            from
============================  ==============================  ===========================================
``/r/sonar``, ``/r/ir``       ``sensor_msgs/msg/LaserScan``   every Scan: 16 rangers, frame ``turret``,
                                                              ranges from the turret's origin (the
                                                              reading plus the robot's radius)
``/r/odom``                   ``nav_msgs/msg/Odometry``       every Scan's dead-reckoned pose, ``odom`` ->
                                                              ``base_link``
``/r/truth``                  ``geometry_msgs/msg/PoseStamped``  GroundTruth, frame ``world``
``/tf``                       ``tf2_msgs/msg/TFMessage``      world -> odom (the drift correction, as in
                                                              ``teseo.tools.foxglove_view``), odom -> base_link,
                                                              base_link -> turret
``/r/<topic>``                ``std_msgs/msg/String``         every other message as JSON (our units:
                                                              metres, degrees, as the field names say)
============================  ==============================  ===========================================

SI units and radians, frames as REP 103 (x forward, y left, z up, counter-clockwise) and REP 105
(``world`` plays ``map``). A bag message's time is the recording's log time (wall-clock), a
header's stamp the sender's stamp on the wall clock (its monotonic stamp plus the recording's
``wall_minus_monotonic_ns``).
"""

from __future__ import annotations

import json
import logging
import math
from collections import Counter
from pathlib import Path
from typing import Any

from runtime.codec import DecodeError
from schemas import GroundTruth, Scan
from schemas.messages import IR_MAX_M
from services.robot import NOMAD
from teseo.tools.foxglove_view import DriftCorrection, turret_yaw, xyt
from teseo.tools.playback import describe, read_recording

LASER = "sensor_msgs/msg/LaserScan"
ODOMETRY = "nav_msgs/msg/Odometry"
POSE = "geometry_msgs/msg/PoseStamped"
TF = "tf2_msgs/msg/TFMessage"
STRING = "std_msgs/msg/String"

log = logging.getLogger("teseo.ros2")


class ExportError(ValueError):
    """A recording that cannot be exported, or an output folder that exists."""


def _wall_offset(path: Path) -> tuple[int, int]:
    """(offset of the header stamps, offset of the log times) to the wall clock, from the recording's metadata."""
    meta = describe(path)["metadata"].get("teseo", {})
    offset = int(meta.get("wall_minus_monotonic_ns", 0))
    # older recordings logged on the monotonic clock
    return offset, 0 if meta.get("log_clock") == "wall" else offset


class _Builder:
    """Our messages as rosbags message objects (``typestore`` types), one robot at a time."""

    def __init__(self, typestore, stamp_offset_ns: int):
        self.ts = typestore
        self.offset = stamp_offset_ns
        self.corrections: dict[str, DriftCorrection] = {}

    def t(self, name: str):
        return self.ts.types[name]

    def header(self, stamp_ns: int, frame: str):
        ns = stamp_ns + self.offset
        time = self.t("builtin_interfaces/msg/Time")(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        return self.t("std_msgs/msg/Header")(stamp=time, frame_id=frame)

    def quaternion(self, yaw: float):
        return self.t("geometry_msgs/msg/Quaternion")(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))

    def pose(self, p: tuple[float, float, float]):
        g = "geometry_msgs/msg/"
        return self.t(g + "Pose")(position=self.t(g + "Point")(x=p[0], y=p[1], z=0.0), orientation=self.quaternion(p[2]))

    def transform(self, stamp_ns: int, parent: str, child: str, p: tuple[float, float, float]):
        g = "geometry_msgs/msg/"
        return self.t(g + "TransformStamped")(
            header=self.header(stamp_ns, parent), child_frame_id=child,
            transform=self.t(g + "Transform")(translation=self.t(g + "Vector3")(x=p[0], y=p[1], z=0.0),
                                              rotation=self.quaternion(p[2])))

    def laser(self, stamp_ns: int, readings: list[float], range_m: tuple[float, float]):
        import numpy as np

        n = len(readings)
        r = NOMAD.radius_m
        return self.t(LASER)(header=self.header(stamp_ns, "turret"), angle_min=0.0,
                             angle_max=2 * math.pi * (n - 1) / n, angle_increment=2 * math.pi / n, time_increment=0.0,
                             scan_time=0.0, range_min=range_m[0] + r, range_max=range_m[1] + r,
                             ranges=np.asarray(readings, dtype=np.float32) + np.float32(r),
                             intensities=np.zeros(0, dtype=np.float32))

    def scan(self, robot: str, msg: Scan) -> list[tuple[str, str, Any]]:
        import numpy as np

        h = msg.header
        odom = xyt(msg.odom)
        g = "geometry_msgs/msg/"
        cov = np.zeros(36, dtype=np.float64)  # unknown
        odometry = self.t(ODOMETRY)(
            header=self.header(h.stamp_ns, "odom"), child_frame_id="base_link",
            pose=self.t(g + "PoseWithCovariance")(pose=self.pose(odom), covariance=cov),
            twist=self.t(g + "TwistWithCovariance")(
                twist=self.t(g + "Twist")(linear=self.t(g + "Vector3")(x=0.0, y=0.0, z=0.0),
                                          angular=self.t(g + "Vector3")(x=0.0, y=0.0, z=0.0)), covariance=cov))
        correction = self.corrections.setdefault(robot, DriftCorrection())
        if msg.phase == "settled":
            correction.odom(h.trial, h.step, odom)
        tf = self.t(TF)(transforms=[self.transform(h.stamp_ns, "world", "odom", correction.value),
                                    self.transform(h.stamp_ns, "odom", "base_link", odom),
                                    self.transform(h.stamp_ns, "base_link", "turret", (0.0, 0.0, turret_yaw(msg)))])
        return [(f"/{robot}/sonar", LASER, self.laser(h.stamp_ns, msg.sonar_m, NOMAD.sonar_range_m)),
                (f"/{robot}/ir", LASER, self.laser(h.stamp_ns, msg.ir_m, (NOMAD.ir_range_m[0], IR_MAX_M))),
                (f"/{robot}/odom", ODOMETRY, odometry), ("/tf", TF, tf)]

    def truth(self, robot: str, msg: GroundTruth) -> list[tuple[str, str, Any]]:
        h = msg.header
        pose = xyt(msg.pose)
        out = [(f"/{robot}/truth", POSE, self.t(POSE)(header=self.header(h.stamp_ns, "world"), pose=self.pose(pose)))]
        correction = self.corrections.setdefault(robot, DriftCorrection())
        if correction.truth(h.trial, h.step, pose):
            out.append(("/tf", TF, self.t(TF)(transforms=[self.transform(h.stamp_ns, "world", "odom",
                                                                         correction.value)])))
        return out

    def string(self, robot: str, name: str, msg) -> list[tuple[str, str, Any]]:
        text = json.dumps(msg.model_dump(mode="json"), separators=(",", ":"))
        return [(f"/{robot}/{name}", STRING, self.t(STRING)(data=text))]


def export_ros2(recording: str | Path, out_dir: str | Path) -> Counter[str]:
    """Write the ROS 2 bag ``out_dir`` (a new folder) from ``recording``; the messages written per topic."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    recording, out_dir = Path(recording), Path(out_dir)
    if not recording.is_file():
        raise ExportError(f"{recording} is not a file")
    if out_dir.exists():
        raise ExportError(f"{out_dir} exists; a bag is written into a new folder")
    from mcap.exceptions import McapError

    try:
        stamp_offset, log_offset = _wall_offset(recording)
    except (McapError, ValueError) as exc:  # not MCAP, or not finished (no summary)
        raise ExportError(f"{recording} is not a finished MCAP recording ({exc})") from None
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    builder = _Builder(typestore, stamp_offset)
    counts: Counter[str] = Counter()
    skipped: Counter[str] = Counter()
    connections: dict[str, Any] = {}
    with Writer(out_dir, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for m in read_recording(recording):
            if m.model is None:
                continue
            try:
                msg = m.decode()
            except DecodeError:
                skipped[m.name] += 1  # not valid: the recording keeps it as sent, the bag does not
                continue
            if isinstance(msg, Scan):
                rows = builder.scan(m.robot, msg)
            elif isinstance(msg, GroundTruth):
                rows = builder.truth(m.robot, msg)
            else:
                rows = builder.string(m.robot, m.name, msg)
            for topic, msgtype, ros in rows:
                if topic not in connections:
                    connections[topic] = writer.add_connection(topic, msgtype, typestore=typestore)
                writer.write(connections[topic], m.log_time_ns + log_offset, typestore.serialize_cdr(ros, msgtype))
                counts[topic] += 1
    if skipped:
        log.warning("not exported (not valid messages): %s", dict(skipped))
    return counts
