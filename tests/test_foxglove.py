"""Foxglove: the pure view of our messages (teseo.tools.foxglove_view), a recording's Foxglove channels, the live server."""

from __future__ import annotations

import asyncio
import io
import json
import math
import time

import pytest
import zenoh
from mcap.reader import make_reader
from mcap.records import Schema
from mcap_protobuf.decoder import DecoderFactory

from runtime.codec import encode
from runtime.session import isolated_config
from schemas import GroundTruth, Header, LearnerEvent, Point2D, Pose2D, Reinforcement, Scan, TrialControl
from services.options import ServiceOptions
from services.robot import NOMAD
from services.simulator.oracle import oracle_length_m
from services.simulator.world import load_world
from teseo.experiment.plan import ExperimentConfig, run
from teseo.tools.foxglove_view import FoxgloveView, Out, encoded, topic
from teseo.tools.recorder import RECORDING_NAME, Recorder

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")  # the SDK's own foxglove.schemas alias

R = "r1"
WORLD = load_world("office_corridor")
OFFSET = 1_700_000_000_000_000_000  # wall minus monotonic


def _decode(out: Out):
    """A protobuf message back from the bytes the recording and the server carry."""
    name, encoding, data, message_encoding, payload = encoded(out)
    if message_encoding == "json":
        return json.loads(payload)
    return DecoderFactory().decoder_for("protobuf", Schema(id=1, name=name, encoding=encoding, data=data))(payload)


def _h(step: int, trial: int = 1) -> Header:
    return Header(robot=R, trial=trial, step=step, stamp_ns=1_000 + step)


def _scan(step: int, odom: tuple[float, float, float], turret_deg: float = 30.0, phase: str = "settled") -> Scan:
    return Scan(header=_h(step), phase=phase, sonar_m=[0.5 + 0.1 * i for i in range(16)],
                ir_m=[0.6 if i % 2 else 0.1 for i in range(16)], bumpers=[False] * 20,
                odom=Pose2D(x=odom[0], y=odom[1], theta_deg=odom[2]), turret_deg=turret_deg)


def _truth(step: int, pose: tuple[float, float, float], path_m: float = 0.0, collision: bool = False) -> GroundTruth:
    return GroundTruth(header=_h(step), pose=Pose2D(x=pose[0], y=pose[1], theta_deg=pose[2]), path_m=path_m,
                       collision=collision)


def _control(event: str, step: int = 0, reason: str = "") -> TrialControl:
    return TrialControl(header=_h(step), event=event, goal=Point2D(x=WORLD.goal.x, y=WORLD.goal.y),
                        goal_tolerance_m=0.3, max_steps=10, reason=reason)


def _by_topic(outs: list[Out]) -> dict[str, list]:
    got: dict[str, list] = {}
    for out in outs:
        got.setdefault(out.topic.rsplit("/", 1)[-1], []).append(_decode(out))
    return got


def _yaw(q) -> float:
    return 2.0 * math.atan2(q.z, q.w)


# -- the pure view -------------------------------------------------------------------------------------------

def test_the_world_scene_has_every_wall_specular_ones_coloured_apart_the_goal_and_the_oracle():
    view = FoxgloveView(R, wall_offset_ns=OFFSET, world_for_trial=lambda trial: WORLD)
    got = _by_topic(view.feed(_control("start")))
    scene = got["world"][0]
    entities = {e.id: e for e in scene.entities}
    assert len(entities["walls"].cubes) == len(WORLD.walls) and len(entities["posts"].cylinders) == len(WORLD.posts)
    colours = {(c.color.r, c.color.g, c.color.b) for c in entities["walls"].cubes}
    assert len(colours) == (2 if any(w.specular for w in WORLD.walls) else 1)
    goal = entities["goal"].cylinders[0]
    assert (goal.pose.position.x, goal.pose.position.y) == (WORLD.goal.x, WORLD.goal.y)
    assert goal.size.x == pytest.approx(0.6)  # the tolerance's diameter
    oracle = entities["oracle"].lines[0].points
    assert (oracle[0].x, oracle[0].y) == (WORLD.start.x, WORLD.start.y) and (oracle[-1].x, oracle[-1].y) == \
        (WORLD.goal.x, WORLD.goal.y)
    assert entities["robot"].frame_id == "base_link" and entities["robot"].frame_locked
    assert scene.entities[0].timestamp.ToNanoseconds() == 1_000 + OFFSET  # wall-clock
    assert len(scene.deletions) == 1  # the previous trial's scene goes


def test_a_scan_is_two_16_ranger_laser_scans_in_the_turret_frame_from_its_origin_and_the_frame_chain():
    view = FoxgloveView(R, wall_offset_ns=OFFSET)
    scan = _scan(0, (1.0, 2.0, 90.0), turret_deg=120.0)
    got = _by_topic(view.feed(scan))
    sonar, ir = got["sonar"][0], got["ir"][0]
    for laser, readings in ((sonar, scan.sonar_m), (ir, scan.ir_m)):
        assert laser.frame_id == "turret" and len(laser.ranges) == 16
        assert list(laser.ranges) == pytest.approx([r + NOMAD.radius_m for r in readings])  # from the centre
        assert laser.start_angle == 0.0 and laser.end_angle == pytest.approx(math.radians(337.5))
        assert laser.timestamp.ToNanoseconds() == scan.header.stamp_ns + OFFSET
    tf = {(t.parent_frame_id, t.child_frame_id): t for t in got["tf"][0].transforms}
    assert set(tf) == {("world", "odom"), ("odom", "base_link"), ("base_link", "turret")}
    base = tf[("odom", "base_link")]
    assert (base.translation.x, base.translation.y) == (1.0, 2.0) and _yaw(base.rotation) == pytest.approx(math.pi / 2)
    assert _yaw(tf[("base_link", "turret")].rotation) == pytest.approx(math.radians(30.0))  # turret - heading


def test_world_to_odom_is_the_drift_correction_identity_at_reset_and_the_paths_show_both_poses():
    view = FoxgloveView(R, world_for_trial=lambda trial: WORLD)
    view.feed(_control("start"))
    start = (WORLD.start.x, WORLD.start.y, 0.0)
    outs = view.feed(_truth(0, start)) + view.feed(_scan(0, start))
    correction = next(t for t in _by_topic(outs)["tf"][-1].transforms if t.child_frame_id == "odom")
    assert (correction.translation.x, correction.translation.y, _yaw(correction.rotation)) == \
        pytest.approx((0.0, 0.0, 0.0))
    # the robot went 0.3 m along x, its odometry says 0.25 m and 10 degrees
    outs = view.feed(_scan(1, (start[0] + 0.25, start[1], 10.0))) + \
        view.feed(_truth(1, (start[0] + 0.3, start[1], 0.0), path_m=0.3, collision=True))
    got = _by_topic(outs)
    # the last transform, once the truth and the odometry of step 1 are in: world -> odom -> base_link puts
    # base_link at the truth
    odom = next(t for t in got["tf"][-1].transforms if t.child_frame_id == "odom")
    yaw = _yaw(odom.rotation)
    bx = odom.translation.x + math.cos(yaw) * (start[0] + 0.25) - math.sin(yaw) * start[1]
    by = odom.translation.y + math.sin(yaw) * (start[0] + 0.25) + math.cos(yaw) * start[1]
    assert (bx, by, yaw) == pytest.approx((start[0] + 0.3, start[1], math.radians(-10.0)))
    paths = {e.id: e for e in got["paths"][0].entities}
    true_line, believed_line = paths["path"].lines
    assert [c for p in true_line.points for c in (p.x, p.y)] == pytest.approx([*start[:2], start[0] + 0.3, start[1]])
    assert [c for p in believed_line.points for c in (p.x, p.y)] == \
        pytest.approx([*start[:2], start[0] + 0.25, start[1]])
    assert len(paths["collisions"].spheres) == 1
    # the trial's end: its path against the oracle's; the next trial's scene shows it as the first trajectory
    summary = _by_topic(view.feed(_control("end", 1, "step_limit")))["trials"][0]
    oracle_m = oracle_length_m(WORLD)
    assert summary["path_m"] == pytest.approx(0.3) and summary["path_ratio"] == pytest.approx(0.3 / oracle_m, rel=1e-6)
    assert summary["collisions"] == 1 and summary["reached"] is False
    ids = {e.id for e in _by_topic(view.feed(_control("start")))["world"][0].entities}
    assert "first_path" in ids


def test_decisions_and_reinforcements_are_json_the_plot_panel_reads():
    view = FoxgloveView(R)
    event = LearnerEvent(header=_h(3), source="network", module=2, pa_deg=12.5, s_deg=3.0, z=-0.4, b_j=-1.2,
                         reason="own")
    decision = _by_topic(view.feed(event))["decisions"][0]
    assert {k: decision[k] for k in ("trial", "step", "source", "module", "pa_deg", "s_deg", "z", "b_j", "reflex")} \
        == {"trial": 1, "step": 3, "source": "network", "module": 2, "pa_deg": 12.5, "s_deg": 3.0, "z": -0.4,
            "b_j": -1.2, "reflex": 0}
    z = _by_topic(view.feed(Reinforcement(header=_h(3), z=-0.5, components={"goal": -0.5}, goal_reached=False,
                                          collision=False, goal_distance_m=2.0)))["reinforcement"][0]
    assert z["z"] == -0.5 and z["components"] == {"goal": -0.5}
    _, encoding, schema, message_encoding, _ = encoded(Out(topic(R, "decisions"), decision))
    assert (encoding, message_encoding) == ("jsonschema", "json") and "pa_deg" in json.loads(schema)["properties"]


# -- a recording ----------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    out = tmp_path_factory.mktemp("fox") / "run"
    before = time.time_ns()
    config = ExperimentConfig(options=ServiceOptions(seed=3), trials=1, max_steps=10, out=str(out), inproc=True,
                              plots=False, record=True)
    result = run(config, out=io.StringIO(), err=io.StringIO())
    return out / RECORDING_NAME, result, before, time.time_ns()


def test_a_recording_has_the_foxglove_channels_beside_the_msgpack_ones_on_wall_clock_log_times(recording):
    path, result, before, after = recording
    factory = DecoderFactory()
    seen: dict[str, list] = {}
    encodings: dict[str, tuple[str, str]] = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            assert before <= message.log_time <= after  # Unix ns, not the time since boot
            encodings[channel.topic] = (channel.message_encoding, schema.name)
            if channel.topic.startswith("foxglove/"):
                decode = factory.decoder_for(channel.message_encoding, schema) if schema.encoding == "protobuf" \
                    else json.loads
                seen.setdefault(channel.topic, []).append(decode(message.data))
    fox = {t: v for t, v in encodings.items() if t.startswith("foxglove/")}
    assert fox == {topic(R, "world"): ("protobuf", "foxglove.SceneUpdate"),
                   topic(R, "paths"): ("protobuf", "foxglove.SceneUpdate"),
                   topic(R, "tf"): ("protobuf", "foxglove.FrameTransforms"),
                   topic(R, "sonar"): ("protobuf", "foxglove.LaserScan"),
                   topic(R, "ir"): ("protobuf", "foxglove.LaserScan"),
                   topic(R, "decisions"): ("json", "teseo.foxglove.Decision"),
                   topic(R, "reinforcement"): ("json", "teseo.foxglove.Reinforcement"),
                   topic(R, "trials"): ("json", "teseo.foxglove.TrialSummary")}
    assert encodings[f"teseo/{R}/body/scan"] == ("msgpack", "teseo.Scan")  # the raw bytes are kept
    steps = result.steps
    assert len(seen[topic(R, "decisions")]) == steps + 1 and len(seen[topic(R, "reinforcement")]) == steps
    scans = seen[topic(R, "sonar")]
    assert len(scans) == len(seen[topic(R, "ir")]) > steps and all(len(s.ranges) == 16 for s in scans)
    assert all(min(s.ranges) >= NOMAD.radius_m for s in scans)
    world = {e.id: e for e in seen[topic(R, "world")][0].entities}
    assert len(world["walls"].cubes) == len(load_world("office_corridor").walls)
    trial = seen[topic(R, "trials")][0]
    assert trial["steps"] == steps and trial["path_ratio"] == pytest.approx(trial["path_m"] / trial["oracle_m"])
    frames = {(t.parent_frame_id, t.child_frame_id) for m in seen[topic(R, "tf")] for t in m.transforms}
    assert frames == {("world", "odom"), ("odom", "base_link"), ("base_link", "turret")}


# -- live ------------------------------------------------------------------------------------------------------

def test_the_live_server_advertises_the_foxglove_channels_to_a_websocket_client():
    from websockets.asyncio.client import connect

    from teseo.tools.foxglove_live import LiveServer

    live = LiveServer(port=0)  # loopback, a free port
    with zenoh.open(isolated_config()) as session, Recorder(session, None, robot=R, live=live) as recorder:
        session.put(f"teseo/{R}/trial", encode(_control("start")))
        session.put(f"teseo/{R}/body/scan", encode(_scan(0, (0.8, 0.8, 0.0))))
        deadline = time.monotonic() + 10
        while live.sent < 5 and time.monotonic() < deadline:  # world, paths, tf, sonar, ir
            time.sleep(0.01)

        async def advertised() -> set[str]:
            topics: set[str] = set()
            async with connect(live.url, subprotocols=["foxglove.sdk.v1"], open_timeout=10) as ws:
                while not {topic(R, "sonar"), topic(R, "tf")} <= topics:
                    message = await asyncio.wait_for(ws.recv(), timeout=10)
                    if isinstance(message, str) and json.loads(message).get("op") == "advertise":
                        topics |= {c["topic"] for c in json.loads(message)["channels"]}
            return topics

        topics = asyncio.run(advertised())
        assert recorder.path is None and recorder.messages == 2
    assert {topic(R, n) for n in ("world", "paths", "tf", "sonar", "ir")} <= topics


def test_the_shipped_layout_is_the_one_the_module_builds_and_names_the_channels():
    from pathlib import Path

    from teseo.tools.foxglove_layout import build

    shipped = json.loads((Path(__file__).resolve().parent.parent / "deploy" / "foxglove-layout.json").read_text())
    assert shipped == build(R)
    text = json.dumps(shipped)
    for name in ("world", "paths", "sonar", "ir", "decisions", "reinforcement", "trials"):
        assert topic(R, name) in text
    panels = [item["content"]["panelType"] for item in shipped["content"]["items"][1]["content"]["items"]]
    assert shipped["content"]["items"][0]["content"]["panelType"] == "ThreeDee" and panels.count("Plot") == 2
