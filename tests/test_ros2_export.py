"""`teseo export ros2`: a recording as a ROS 2 bag, read back with rosbags (types, counts, units, frames)."""

from __future__ import annotations

import io
import json
import math
from collections import Counter

import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from services.options import ServiceOptions
from services.robot import NOMAD
from teseo.experiment.plan import ExperimentConfig, run
from teseo.tools.playback import describe, read_recording
from teseo.tools.recorder import RECORDING_NAME
from teseo.tools.ros2_export import export_ros2

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

R = "r1"


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    out = tmp_path_factory.mktemp("ros2") / "run"
    config = ExperimentConfig(options=ServiceOptions(seed=3), trials=1, max_steps=10, out=str(out), inproc=True,
                              plots=False, record=True)
    run(config, out=io.StringIO(), err=io.StringIO())
    recording = out / RECORDING_NAME
    counts = export_ros2(recording, out / "bag")
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    with Reader(out / "bag") as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        storage = (out / "bag" / "metadata.yaml").read_text()
        messages = [(c.topic, t, typestore.deserialize_cdr(raw, c.msgtype)) for c, t, raw in reader.messages()]
    return recording, counts, types, storage, messages


def test_the_bag_has_standard_types_one_per_source_message(bag):
    recording, counts, types, storage, messages = bag
    assert "storage_identifier: mcap" in storage
    assert {t: types[t] for t in (f"/{R}/sonar", f"/{R}/ir", f"/{R}/odom", f"/{R}/truth", "/tf", f"/{R}/trial",
                                  f"/{R}/learner/event")} == {
        f"/{R}/sonar": "sensor_msgs/msg/LaserScan", f"/{R}/ir": "sensor_msgs/msg/LaserScan",
        f"/{R}/odom": "nav_msgs/msg/Odometry", f"/{R}/truth": "geometry_msgs/msg/PoseStamped",
        "/tf": "tf2_msgs/msg/TFMessage", f"/{R}/trial": "std_msgs/msg/String",
        f"/{R}/learner/event": "std_msgs/msg/String"}
    recorded = describe(recording)["channels"]
    got = Counter(topic for topic, _, _ in messages)
    assert got == counts
    scans = recorded[f"teseo/{R}/body/scan"]["count"]
    assert got[f"/{R}/sonar"] == got[f"/{R}/ir"] == got[f"/{R}/odom"] == scans
    assert got[f"/{R}/truth"] == recorded[f"teseo/{R}/sim/truth"]["count"]
    assert got[f"/{R}/trial"] == 2 and got["/tf"] >= scans
    stamps = [t for _, t, _ in messages]
    assert stamps == sorted(stamps)


def test_ranges_are_metres_from_the_turret_s_origin_angles_radians_frames_rep_105(bag):
    recording, _, _, _, messages = bag
    sent = [m.decode() for m in read_recording(recording, topics=["body/scan"])]
    sonar = [msg for topic, _, msg in messages if topic == f"/{R}/sonar"]
    ir = [msg for topic, _, msg in messages if topic == f"/{R}/ir"]
    for laser, scan, infra in zip(sonar, sent, ir, strict=False):
        assert laser.header.frame_id == "turret" and len(laser.ranges) == 16
        assert list(laser.ranges) == pytest.approx([r + NOMAD.radius_m for r in scan.sonar_m], abs=1e-6)
        assert list(infra.ranges) == pytest.approx([r + NOMAD.radius_m for r in scan.ir_m], abs=1e-6)
        assert laser.angle_increment == pytest.approx(math.pi / 8)
        assert laser.angle_max == pytest.approx(math.radians(337.5)) and laser.angle_min == 0.0
        assert laser.range_max == pytest.approx(6.5 + NOMAD.radius_m)
    odom = [msg for topic, _, msg in messages if topic == f"/{R}/odom"]
    for o, scan in zip(odom, sent, strict=False):
        assert (o.header.frame_id, o.child_frame_id) == ("odom", "base_link")
        q = o.pose.pose.orientation
        assert 2 * math.atan2(q.z, q.w) == pytest.approx(math.radians(scan.odom.theta_deg), abs=1e-9)
        assert o.pose.pose.position.x == scan.odom.x
    truth = [msg for topic, _, msg in messages if topic == f"/{R}/truth"]
    assert all(t.header.frame_id == "world" for t in truth)
    frames = {(tf.header.frame_id, tf.child_frame_id) for topic, _, msg in messages if topic == "/tf"
              for tf in msg.transforms}
    assert frames == {("world", "odom"), ("odom", "base_link"), ("base_link", "turret")}
    # header stamps on the wall clock, like the bag's times
    offset = int(describe(recording)["metadata"]["teseo"]["wall_minus_monotonic_ns"])
    stamp = sonar[0].header.stamp
    assert stamp.sec * 10**9 + stamp.nanosec == sent[0].header.stamp_ns + offset


def test_the_rest_is_json_strings_of_the_messages(bag):
    _, _, _, _, messages = bag
    trial = [json.loads(msg.data) for topic, _, msg in messages if topic == f"/{R}/trial"]
    assert [t["event"] for t in trial] == ["start", "end"] and trial[0]["header"]["robot"] == R


def test_export_refuses_an_existing_folder_and_a_file_that_is_not_mcap(tmp_path, capsys):
    from teseo.cli import main

    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"not mcap")
    assert main(["export", "ros2", str(bad), str(tmp_path / "bag")]) == 2
    assert "not a finished MCAP recording" in capsys.readouterr().err
    assert main(["export", "ros2", str(bad), str(tmp_path)]) == 2
    assert "exists" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["export", "ros2", "--help"], ["run", "--help"], ["record", "--help"]],
                         ids=" ".join)
def test_help_needs_neither_foxglove_nor_rosbags(argv, subprocess_env):
    import subprocess
    import sys
    from pathlib import Path

    from tests.test_cli import _BLOCKED_HELP

    blocked = _BLOCKED_HELP.replace('BLOCKED = (', 'BLOCKED = ("foxglove", "rosbags", "mcap_protobuf", ')
    result = subprocess.run([sys.executable, "-c", blocked, *argv], env=subprocess_env,
                            cwd=Path(__file__).resolve().parent.parent, capture_output=True, text=True, timeout=30,
                            check=False)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f"usage: teseo {argv[0]}")
