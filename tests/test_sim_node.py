"""The simulator service alone over a real Zenoh router, driven by a test bus playing runner and safety."""

from __future__ import annotations

import threading
import time
from typing import ClassVar

import pytest
import zenoh

from runtime.bus import Bus
from runtime.codec import decode
from runtime.session import load_config
from schemas import (
    Empty,
    Header,
    MotorCommand,
    Point2D,
    Pose2D,
    ResetRequest,
    SafetyVerdict,
    Scan,
    StepReport,
)
from schemas import topics as T
from services.options import ServiceOptions
from services.simulator.node import build

ROBOT = "r1"
SUB = 0.254 / 8


def _wait(predicate, timeout=10.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.005)
    return predicate()


class Harness:
    """Runner and safety stand-in: records what the body publishes and answers sub-step scans with ``policy``.

    One wildcard subscriber receives everything, so the recorded order is the body's publication order
    (separate zenoh-python subscribers each call back on their own thread: no order across keys).
    """

    TOPICS: ClassVar[dict] = {T.SCAN.name: T.SCAN, T.STEP.name: T.STEP, T.TRUTH.name: T.TRUTH}

    def __init__(self, session: zenoh.Session):
        self.bus = Bus(session, ROBOT, "tester")
        self.events: list[tuple[str, object]] = []
        self.lock = threading.Lock()
        self.policy = lambda scan: SafetyVerdict(header=scan.header, substep=scan.substep, verdict="continue")
        self.alive: set[str] = set()
        prefix = self.bus.key("")
        self._sub = session.declare_subscriber(self.bus.key("**"), lambda sample: self._on_sample(prefix, sample))
        self.bus.watch_alive(lambda service, up: self.alive.add(service) if up else self.alive.discard(service))

    def _on_sample(self, prefix: str, sample: zenoh.Sample) -> None:
        topic = self.TOPICS.get(str(sample.key_expr)[len(prefix):])
        if topic is not None:
            msg = decode(topic.model, sample.payload.to_bytes())
            self.bus.call_soon(self._handle, msg)

    def _handle(self, msg) -> None:
        kind = msg.phase if isinstance(msg, Scan) else "step" if isinstance(msg, StepReport) else "truth"
        with self.lock:
            self.events.append((kind, msg))
        if kind == "substep":
            verdict = self.policy(msg)
            if verdict is not None:
                self.bus.put(T.VERDICT, verdict)

    def close(self) -> None:
        self._sub.undeclare()
        self.bus.close()

    def since(self, mark: int) -> list[tuple[str, object]]:
        with self.lock:
            return list(self.events[mark:])

    def wait_settled(self, trial: int, step: int, mark: int) -> list[tuple[str, object]]:
        assert _wait(lambda: any(k == "settled" and m.header.step == step and m.header.trial == trial
                                 for k, m in self.since(mark))), f"no settled scan ({trial}, {step})"
        return self.since(mark)

    def status(self) -> dict:
        (reply,) = self.bus.query(T.status_topic("simulator"), Empty(header=Header(robot=ROBOT, trial=0, step=0)))
        return reply.rejected

    def command(self, trial: int, step: int, heading: float = 45.0) -> None:
        self.bus.put(T.CMD, MotorCommand(header=Header(robot=ROBOT, trial=trial, step=step), heading_deg=heading,
                                         distance_m=0.254))

    def reset(self, trial: int, seed: int = 4, pose: Pose2D | None = None):
        request = ResetRequest(header=Header(robot=ROBOT, trial=trial, step=0), goal=Point2D(x=8.6, y=4.9), seed=seed,
                               pose=pose)
        (reply,) = self.bus.query(T.RESET, request)
        return reply


@pytest.fixture
def rig(router_endpoint, request):
    """(tester, node): the simulator node on its own session, the tester on another, both on the router."""
    options = ServiceOptions(robot=ROBOT, world="office_corridor", seed=3, stepping=request.param,
                             extra={"sim.verdict_timeout_s": "0.3"})
    with zenoh.open(load_config("local", connect=[router_endpoint])) as s_node, \
            zenoh.open(load_config("local", connect=[router_endpoint])) as s_test:
        tester = Harness(s_test)
        node = build(Bus(s_node, ROBOT, "simulator"), options)
        node.start()
        assert _wait(lambda: "simulator" in tester.alive)
        (info,) = tester.bus.query(T.INFO, Empty(header=Header(robot=ROBOT, trial=0, step=0)))
        assert info.simulated and info.world == "office_corridor" and info.stepping == request.param
        assert info.robot_radius_m == 0.225 and info.sonar_range_m == [0.15, 6.5] and info.ir_range_m == [0.0, 0.6]
        try:
            yield tester, node
        finally:
            tester.close()
            node.close()
            assert not node.bus.errors


def _kinds(events) -> list[str]:
    return [k if k not in ("substep",) else f"substep{m.substep}" for k, m in events]


@pytest.mark.parametrize("rig", ["lockstep"], indirect=True)
def test_lockstep_protocol_reset_step_rejections_retract_and_missed_verdict(rig):
    tester, node = rig
    # Reset: reply, then GroundTruth(t, 0) and the settled Scan(t, 0).
    assert tester.reset(1).ok
    events = tester.wait_settled(1, 0, 0)
    assert _kinds(events) == ["truth", "settled"]
    assert events[0][1].pose.x == 0.8 and events[0][1].path_m == 0.0

    # One step: 8 sub-step scans, each answered, then StepReport, GroundTruth, settled scan, in that order.
    mark = len(tester.events)
    tester.command(1, 0)
    events = tester.wait_settled(1, 1, mark)
    assert _kinds(events) == [f"substep{k}" for k in range(1, 9)] + ["step", "truth", "settled"]
    assert all(m.header.step == 0 for k, m in events[:9])
    report, truth = events[8][1], events[9][1]
    assert report.substeps == 8 and not report.stopped and not report.collision
    assert report.travelled_m == pytest.approx(0.254, rel=0.02)
    assert truth.header.step == 1 and truth.path_m == pytest.approx(0.254)
    moved_to = truth.pose

    # Stale and malformed commands are rejected and counted; the body does not move.
    mark = len(tester.events)
    tester.command(1, 0)  # duplicate
    tester.command(2, 1)  # another trial
    tester.command(1, 7)  # a step not reached
    tester.bus.put_raw(T.CMD.name, b"\x81\xa6header\x01")  # not a MotorCommand
    expected = {"body/cmd:duplicate": 1, "body/cmd:other_trial": 1, "body/cmd:wrong_step": 1, "body/cmd:invalid": 1}
    assert _wait(lambda: all(tester.status().get(k) == v for k, v in expected.items()))
    assert tester.since(mark) == []
    assert node.body.true_pose == (moved_to.x, moved_to.y, moved_to.theta_deg)
    (now,) = tester.bus.query(T.TRUTH_POSE, Empty(header=Header(robot=ROBOT, trial=1, step=1)))
    assert now.pose == moved_to and now.header.step == 1  # the ground-truth query (sim only)

    # stop_retract at sub-step 2: the body stops and backs up.
    tester.policy = lambda s: SafetyVerdict(header=s.header, substep=s.substep, retract_m=0.1, reason="test",
                                            verdict="stop_retract" if s.substep == 2 else "continue")
    tester.command(1, 1, heading=45.0)
    events = tester.wait_settled(1, 2, mark)
    assert _kinds(events) == ["substep1", "substep2", "step", "truth", "settled"]
    report, truth = events[2][1], events[3][1]
    assert report.stopped and report.substeps == 2 and report.retracted_m == pytest.approx(0.1, rel=0.02)
    assert truth.path_m == pytest.approx(2 * SUB + 0.1)
    assert truth.pose.x != moved_to.x

    # A missed verdict stops the motion (fail-safe) and is counted; a command during the motion is refused.
    def silent(scan):
        tester.command(1, 2)  # arrives while the body waits for this verdict (and no verdict is sent)

    tester.policy = silent
    mark = len(tester.events)
    tester.command(1, 2)
    events = tester.wait_settled(1, 3, mark)
    assert _kinds(events) == ["substep1", "step", "truth", "settled"]
    assert events[1][1].stopped and events[1][1].substeps == 1
    rejected = tester.status()
    assert rejected.get("body/verdict:missed") == 1
    assert rejected.get("body/cmd:while_moving", 0) + rejected.get("body/cmd:duplicate", 0) >= 2


@pytest.mark.parametrize("rig", ["lockstep"], indirect=True)
def test_reset_to_a_given_pose_puts_the_body_and_its_odometry_there(rig):
    tester, _node = rig
    pose = Pose2D(x=2.0, y=1.5, theta_deg=30.0)
    assert tester.reset(1, pose=pose).ok
    (truth, settled) = [m for _, m in tester.wait_settled(1, 0, 0)]
    assert truth.pose.x == pytest.approx(2.0) and truth.pose.y == pytest.approx(1.5)
    assert (settled.odom.x, settled.odom.y) == pytest.approx((2.0, 1.5))
    (now,) = tester.bus.query(T.TRUTH_POSE, Empty(header=Header(robot=ROBOT, trial=1, step=0)))
    assert now.pose == truth.pose


@pytest.mark.parametrize("rig", ["realtime"], indirect=True)
def test_realtime_paces_sub_steps_and_applies_a_late_stop(rig):
    tester, _ = rig
    assert tester.reset(1).ok
    tester.wait_settled(1, 0, 0)
    mark = len(tester.events)
    started = time.monotonic()
    tester.command(1, 0)
    events = tester.wait_settled(1, 1, mark)
    assert time.monotonic() - started >= 7 * SUB / 0.5  # paced at the robot's speed
    assert _kinds(events) == [f"substep{k}" for k in range(1, 9)] + ["step", "truth", "settled"]
    assert not events[8][1].stopped

    tester.policy = lambda s: SafetyVerdict(header=s.header, substep=s.substep, retract_m=0.05,
                                            verdict="stop_retract" if s.substep == 2 else "continue")
    mark = len(tester.events)
    tester.command(1, 1)
    events = tester.wait_settled(1, 2, mark)
    report = next(m for k, m in events if k == "step")
    assert report.stopped and 2 <= report.substeps <= 8 and report.retracted_m == pytest.approx(0.05, rel=0.02)
    assert _kinds(events)[-3:] == ["step", "truth", "settled"]
