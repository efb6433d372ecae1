"""The hardware-bridge conformance suite against the simulator, in both stepping modes, and against bodies
that break the contract (docs/hardware-bridge.md)."""

from __future__ import annotations

import subprocess
import sys

import pytest
import zenoh

from examples.bridge_skeleton import BridgeNode, KinematicRobot
from examples.bridge_skeleton import build as build_bridge
from runtime.bus import Bus
from runtime.session import load_config
from schemas import GroundTruth
from schemas import topics as T
from services.node import Node
from services.options import ServiceOptions
from services.simulator.node import SimulatorNode, build
from services.simulator.world import load_world
from teseo.tools.body_conformance import Check, ConformanceConfig, Suite, table

FAST = {"sim.verdict_timeout_s": "0.5"}  # the missed-verdict check waits this long


def _session(endpoint: str) -> zenoh.Session:
    return zenoh.open(load_config("local", connect=[endpoint]))


@pytest.fixture
def body(router_endpoint, request):
    """The simulator on its own session, connected to the test router; the parameter is its stepping mode."""
    stepping, node_class = request.param if isinstance(request.param, tuple) else (request.param, None)
    with _session(router_endpoint) as session:
        node = build(Bus(session, "r7", "simulator"), ServiceOptions(robot="r7", stepping=stepping, extra=FAST))
        if node_class is not None:
            node.__class__ = node_class
        node.start()
        try:
            yield router_endpoint
        finally:
            node.close()


def _suite(endpoint: str) -> list:
    with _session(endpoint) as session:
        bus = Bus(session, "r7", "conformance")
        try:
            return Suite(bus, ConformanceConfig(motion_timeout_s=10.0)).run()
        finally:
            bus.close()


#: The checks of issue 27, each catching one misreading of the contract (the broken bodies below).
PATH = "GroundTruth.path_m is the step's own path (travelled + retracted), not the trial's"
RANGES = "ranges are measured from the robot's surface (a pose beside a wall, the map's geometry)"
REPLY_FIRST = "reset: the reply comes first, before the body publishes anything"
RESET_ORDER = "reset: then GroundTruth(t, 0), then the settled Scan(t, 0)"
ALL_CONTINUE = "an all-continue motion covers the commanded distance, every sub-step scanned and verdicted"
CONTACT = "a contact: the bumpers towards it are pressed, StepReport and GroundTruth say collision"
NEW_CHECKS = (PATH, RANGES, REPLY_FIRST, RESET_ORDER, ALL_CONTINUE, CONTACT)


BEACON = "the goal beacon: a BeaconReading with every settled Scan, pointing at the goal when detected"


@pytest.mark.parametrize("body", ["lockstep", "realtime"], indirect=True)
def test_the_simulator_passes_every_check(body):
    checks = _suite(body)
    assert all(c.ok and (not c.skipped or c.name == BEACON) for c in checks), table(checks)
    names = " ".join(c.name for c in checks)
    assert "stop_retract at sub-step 2" in names and "missed verdict stops" in names
    assert ("lockstep: the body waits" in names) != ("realtime: sub-steps go on" in names)
    assert all(name in names for name in NEW_CHECKS)


class NoWaitBody(SimulatorNode):
    """Breaks the lockstep contract: it never waits for a verdict (so it ignores stop_retract too)."""

    def _lockstep(self, t: int, n: int) -> None:
        while not self.body.motion_done:
            self.bus.put_raw("body/scan", b"")  # noise a real bug might add: refused by every subscriber
            reading = self.body.substep()
            from schemas import topics as T

            self.bus.put(T.SCAN, self._scan(t, n, reading, "substep"))


@pytest.mark.parametrize("body", [("lockstep", NoWaitBody)], indirect=True)
def test_a_body_that_does_not_wait_for_verdicts_fails_the_handshake_checks(body):
    checks = {c.name: c for c in _suite(body)}
    failed = {name for name, c in checks.items() if not c.ok}
    assert "lockstep: the body waits for each verdict" in failed
    assert "stop_retract at sub-step 2: the motion stops there" in failed
    assert "a missed verdict stops the motion after that sub-step" in failed
    assert checks["body/reset (trial 1) answers ok"].ok  # the rest of the contract still holds


class StandIn(Node):
    def setup(self) -> None:
        pass


def test_the_suite_refuses_to_run_beside_a_safety_service(body_endpoint_and_safety):
    checks = _suite(body_endpoint_and_safety)
    assert [c.ok for c in checks] == [True, False]
    assert "no safety service" in checks[-1].name and "stop the safety service" in checks[-1].detail


@pytest.fixture
def body_endpoint_and_safety(router_endpoint):
    with _session(router_endpoint) as session:
        node = build(Bus(session, "r7", "simulator"), ServiceOptions(robot="r7")).start()
        safety = StandIn(Bus(session, "r7", "safety"))
        safety.name = "safety"
        safety.start()
        try:
            yield router_endpoint
        finally:
            safety.close()
            node.close()


@pytest.mark.parametrize("body", ["lockstep"], indirect=True)
def test_teseo_conformance_prints_the_table_and_exits_0_when_every_check_passes(body, subprocess_env):
    done = subprocess.run([sys.executable, "-m", "teseo", "--log-level", "ERROR", "conformance", "--robot", "r7",
                           "--connect", body], check=False, env=subprocess_env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    lines = done.stdout.splitlines()
    assert lines[0].split() == ["check", "result", "detail"]
    assert "FAIL" not in done.stdout and lines[-1].endswith("checks passed")


def test_teseo_conformance_exits_1_when_no_body_answers(router_endpoint, subprocess_env):
    done = subprocess.run([sys.executable, "-m", "teseo", "--log-level", "ERROR", "conformance", "--robot", "r7",
                           "--connect", router_endpoint, "--reply-timeout", "1"], check=False, env=subprocess_env,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 1 and "FAIL" in done.stdout and "alive/simulator" in done.stdout


# -- the reference bridge, and bodies that each break one rule of the contract (issue 27) -------------------

SKELETON_FAST = {"bridge.verdict_timeout_s": "0.5"}


class TrialPath(BridgeNode):
    """GroundTruth.path_m summed over the trial instead of per step."""

    total = 0.0

    def truth(self, trial: int, step: int, path_m: float, collision: bool) -> GroundTruth:
        self.total = 0.0 if step == 0 else self.total + path_m
        return super().truth(trial, step, self.total, collision)


class CentreRobot(KinematicRobot):
    """Rangers measured from the robot's centre, not its surface."""

    def ranges(self) -> tuple[list[float], list[float]]:
        sonar, ir = super().ranges()
        return ([min(r + self.radius_m, 6.5) for r in sonar], [min(r + self.radius_m, 0.6) for r in ir])


class NoResetTruth(BridgeNode):
    """No GroundTruth(t, 0) at a reset, although the body says it is simulated: a lone Scan."""

    def publish_reset(self, t: int) -> None:
        self.publish(T.SCAN, self.scan(t, 0, "settled"))


class PublishBeforeReply(BridgeNode):
    """Publishes the ground truth and the settled scan from inside the reset's handler, before the reply."""

    def after_reply(self, fn, *args) -> None:
        fn(*args)


class SerialVerdicts(BridgeNode):
    """Takes verdicts on the bus's worker, which the motion occupies: each motion ends after sub-step 1, missed."""

    def setup(self) -> None:
        self.bus.queryable(T.RESET, self.on_reset)
        self.bus.queryable(T.INFO, self.on_info)
        self.bus.subscribe(T.TRIAL, self.on_trial)
        self.bus.subscribe(T.CMD, self.on_cmd_arrival, serial=False)
        self.bus.subscribe(T.VERDICT, self.verdicts.put)  # serial: queued behind the motion


class NumbRobot(KinematicRobot):
    """Bumpers that never report a contact."""

    def bumpers(self) -> list[bool]:
        return [False] * 20


@pytest.fixture
def bridge(router_endpoint, request):
    """The reference bridge (``examples/bridge_skeleton.py``), or a broken variant: (node class, robot class)."""
    node_class, robot_class = request.param
    with _session(router_endpoint) as session:
        bus = Bus(session, "r7", "simulator")
        if (node_class, robot_class) == (BridgeNode, KinematicRobot):
            node = build_bridge(bus, ServiceOptions(robot="r7", extra=SKELETON_FAST)).start()
        else:
            node = node_class(bus, robot_class(load_world("office_corridor")), verdict_timeout_s=0.5).start()
        try:
            yield router_endpoint
        finally:
            node.close()


def _by_name(endpoint: str, config: ConformanceConfig | None = None) -> dict[str, Check]:
    with _session(endpoint) as session:
        bus = Bus(session, "r7", "conformance")
        try:
            checks = Suite(bus, config or ConformanceConfig(motion_timeout_s=10.0)).run()
        finally:
            bus.close()
    return {c.name: c for c in checks}


@pytest.mark.parametrize("bridge", [(BridgeNode, KinematicRobot)], indirect=True)
def test_the_reference_bridge_passes_every_check_without_pybullet(bridge):
    checks = _by_name(bridge)  # it has no beacon sensor (optional): that check alone is not run
    assert all(c.ok and (not c.skipped or name == BEACON) for name, c in checks.items()), table(list(checks.values()))
    assert checks[BEACON].skipped
    assert set(NEW_CHECKS) <= set(checks)


BROKEN = [
    pytest.param((TrialPath, KinematicRobot), {PATH}, id="path_summed_over_the_trial"),
    pytest.param((BridgeNode, CentreRobot), {RANGES}, id="ranges_from_the_centre"),
    pytest.param((NoResetTruth, KinematicRobot), {RESET_ORDER}, id="no_ground_truth_at_reset"),
    pytest.param((PublishBeforeReply, KinematicRobot), {REPLY_FIRST}, id="published_before_the_reply"),
    # Its drive into the wall stops after sub-step 1 too, so the contact check fails with it.
    pytest.param((SerialVerdicts, KinematicRobot), {ALL_CONTINUE, CONTACT}, id="verdicts_behind_the_motion"),
    pytest.param((BridgeNode, NumbRobot), {CONTACT}, id="bumpers_never_pressed"),
]


@pytest.mark.parametrize(("bridge", "caught_by"), BROKEN, indirect=["bridge"])
def test_each_break_of_the_contract_fails_its_own_check(bridge, caught_by):
    checks = _by_name(bridge)
    failed = {name for name, c in checks.items() if not c.ok}
    assert caught_by <= failed, table(list(checks.values()))
    assert all(checks[name].rule for name in caught_by)  # the row quotes the contract's rule
    assert failed & set(NEW_CHECKS) == caught_by  # only the check of that break, among the new ones
    assert "body/reset (trial 1) answers ok" not in failed


@pytest.mark.parametrize("bridge", [(SerialVerdicts, KinematicRobot)], indirect=True)
def test_a_body_that_takes_verdicts_behind_its_motion_still_passed_the_old_step_rows(bridge):
    """What issue 27 saw: the commanded-step rows pass although the motion stopped after 1 of 8 sub-steps."""
    checks = _by_name(bridge)
    assert checks["commanded step: sub-step scans, then StepReport, GroundTruth, settled Scan"].ok
    assert checks["lockstep: the body waits for each verdict"].ok
    assert "1 sub-step scans (8+ owed)" in checks[ALL_CONTINUE].detail
    assert not checks["stop_retract at sub-step 2: the motion stops there"].ok


@pytest.mark.parametrize("bridge", [(BridgeNode, KinematicRobot)], indirect=True)
def test_a_body_may_opt_out_of_the_wall_checks_and_they_print_as_not_checked(bridge):
    checks = _by_name(bridge, ConformanceConfig(motion_timeout_s=10.0, skip=frozenset({"ranges", "contact"})))
    assert checks[RANGES].skipped and checks[CONTACT].skipped
    assert all(c.ok for c in checks.values())
    text = table(list(checks.values()))
    assert text.count("not checked") == 4 and text.splitlines()[-1].startswith("3 not checked; ")  # and the beacon


@pytest.mark.parametrize("bridge", [(BridgeNode, KinematicRobot)], indirect=True)
def test_without_a_map_the_wall_checks_fail_and_say_how_to_opt_out(bridge):
    checks = _by_name(bridge, ConformanceConfig(motion_timeout_s=10.0, world="no_such_site"))
    assert not checks[RANGES].ok and not checks[CONTACT].ok
    assert "--skip ranges contact" in checks[RANGES].detail


def test_an_unknown_check_cannot_be_skipped():
    with pytest.raises(ValueError, match="cannot skip"):
        ConformanceConfig(skip=frozenset({"bumpers"}))


def test_the_reference_bridge_runs_as_a_service_and_passes_teseo_conformance(router_endpoint, subprocess_env):
    """What a stranger does: start the bridge under the body's name, then run the suite against it."""
    service = subprocess.Popen([sys.executable, "-m", "teseo", "--log-level", "ERROR", "service",
                                "simulator=examples.bridge_skeleton:build", "--robot", "r7", "--connect", router_endpoint,
                                "--extra", "bridge.verdict_timeout_s=0.5"], env=subprocess_env,
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        done = subprocess.run([sys.executable, "-m", "teseo", "--log-level", "ERROR", "conformance", "--robot", "r7",
                               "--connect", router_endpoint], check=False, env=subprocess_env, capture_output=True,
                              text=True, timeout=120)
    finally:
        service.terminate()
        service.wait(timeout=30)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "FAIL" not in done.stdout and done.stdout.count("not checked") == 2  # the beacon's row and the total
    assert RANGES in done.stdout and CONTACT in done.stdout


def test_teseo_conformance_takes_the_opt_outs_and_a_map():
    from teseo.cli import build_parser

    args = build_parser().parse_args(["conformance", "--robot", "r7", "--skip", "ranges", "contact", "--world", "w.json"])
    assert args.skip == ["ranges", "contact"] and args.world == "w.json"
    with pytest.raises(SystemExit):
        build_parser().parse_args(["conformance", "--robot", "r7", "--skip", "bumpers"])


def test_a_simulator_whose_goal_is_a_beacon_passes_the_beacon_check_too(router_endpoint):
    with _session(router_endpoint) as session:
        node = build(Bus(session, "r7", "simulator"),
                     ServiceOptions(robot="r7", extra={**FAST, "sim.beacon_range_m": "20"}))
        node.start()
        try:
            checks = _suite(router_endpoint)
        finally:
            node.close()
    (beacon,) = [c for c in checks if c.name == BEACON]
    assert beacon.ok and not beacon.skipped and all(c.ok for c in checks), table(checks)
