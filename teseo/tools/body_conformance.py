"""Does a running body keep the hardware-bridge contract (docs/hardware-bridge.md)? ``teseo conformance``.

The suite talks to the body alone, over its keys ``teseo/<robot>/...``, and plays the parts of the
runner (reset) and of safety (motor commands, verdicts). It answers sub-step scans with safety's
own emergency routine, so a real robot under test is still stopped before an obstacle, and it
chooses each motion's heading along the freest sonar direction. No safety service may run on the
robot's keys at the same time (it would answer the sub-step scans too): the suite checks that first.

What it checks, in order (each is one row of the table, PASS or FAIL):

1. liveliness token ``alive/<body>`` and the status query ``status/<body>``;
2. ``body/info``: the sensor layout (16 rangers 22.5 deg apart on the turret, 20 bumpers 18 deg
   apart on the base), ranges, radius, step, stepping mode;
3. ``body/reset``: answered ok, the reply stamped before what the reset publishes, then GroundTruth(t, 0)
   and the settled Scan(t, 0): odometry at the start pose, turret pointing at the goal; the status
   reports the trial;
4. a commanded step: sub-step scans 1..K with the command's trial and step and its heading,
   lockstep: no sub-step scan while a verdict is held back; realtime: sub-steps keep coming (the
   verdicts are asynchronous) at no more than the contract's speed; then StepReport(t, n),
   GroundTruth(t, n + 1), settled Scan(t, n + 1), in that order; the report agrees with the scans
   (sub-steps, clearance, odometry); odometry moved the travelled distance along the heading; the
   turret points at the goal again; answered continue throughout, it covers the commanded distance;
5. a stop_retract verdict at sub-step 2: the motion stops there and backs up ``retract_m``;
6. a replayed reset of the trial, once it has moved, is refused;
7. stale commands (a step already executed, a later step, another trial) move nothing and are
   counted under ``body/cmd`` in the status;
8. a stop_retract verdict of an earlier step does not stop the motion in progress;
9. a missed verdict stops the motion (lockstep: right after that sub-step) and is counted as
   ``body/verdict:missed``;
10. the trial's start again (a service came back) makes the body resend its last StepReport and
    settled Scan, counted ``trial:duplicate``;
11. (skippable: ``ranges``) a new trial reset at a pose beside a wall of the body's map: the ranges
    are the map's distances from the robot's surface;
12. (skippable: ``contact``) a step into that wall: collision, and the bumpers towards it pressed;
13. every GroundTruth's ``path_m`` is its own step's path (travelled + retracted), 0 at a reset;
14. (only for a body whose WorldInfo declares a beacon) a BeaconReading with every settled Scan of a
    motion, its bearing (and range) pointing at the goal when detected.

A failed row is printed with the rule of docs/hardware-bridge.md it broke; a skipped one as not checked.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import zenoh
from pydantic import BaseModel

from runtime.bus import Bus
from runtime.codec import DecodeError, decode, encode
from schemas import (
    BeaconReading,
    Empty,
    GroundTruth,
    Header,
    MotorCommand,
    Point2D,
    Pose2D,
    ResetReply,
    ResetRequest,
    SafetyVerdict,
    Scan,
    ServiceStatus,
    StepReport,
    TrialControl,
    WorldInfo,
)
from schemas import topics as T
from schemas.topics import status_topic
from services.robot import NOMAD, wrap_deg
from services.safety.config import SafetyConfig
from services.safety.emergency import EmergencyRoutine
from services.simulator.contract import SUBSTEP_MAX_M, substep_count
from services.simulator.geometry import ContactModel, ray_distances, visibility
from services.simulator.world import World, WorldError, load_world, primitives

#: Checks a body may opt out of (``ConformanceConfig.skip``, ``--skip``): they are then printed as not
#: checked. Both need the robot put at a pose beside a wall of a known map, which a real robot's reset
#: cannot do (the operator places it); "contact" also drives it into that wall on purpose.
SKIPPABLE = {"ranges": "ranges measured from the surface, at a pose beside a wall of the body's world",
             "contact": "a deliberate contact with that wall: bumpers and collision"}
WALL_GAP_M = 0.2  # the pose beside a wall: this far from the robot's surface to the wall ahead


@dataclass(frozen=True)
class ConformanceConfig:
    """How long to wait and how close is close enough (the defaults suit the simulator and a real Nomad)."""

    body_service: str = "simulator"  # the body's service name: alive/<name>, status/<name>
    reply_timeout_s: float = 10.0  # a query's answer; the settled scan after a reset
    motion_timeout_s: float = 20.0  # one whole motion, the body's own verdict timeout included
    hold_s: float = 0.2  # the first verdict of a motion is held back this long
    quiet_s: float = 0.5  # a refused command must leave the body silent this long
    angle_tol_deg: float = 1.0  # commanded heading vs the odometry heading
    turret_tol_deg: float = 5.0  # turret vs the goal's bearing (a real turret may lag a little)
    odom_tol_m: float = 0.01  # odometry displacement vs the reported travel
    retract_m: float = 0.05  # asked for in the stop_retract check
    speed_mps: float = 0.5  # realtime mode: the contract's translation speed (sub-steps no faster)
    seed: int = 1  # the reset's noise seed (the simulator's; a real robot ignores it)
    world: str = ""  # the body's map (bundled name or file) for the wall checks; "" = WorldInfo.world
    skip: frozenset[str] = frozenset()  # of SKIPPABLE: printed as not checked
    path_tol_m: float = 0.005  # GroundTruth.path_m vs travelled + retracted (plus 3 %: odometry's scale error)
    range_tol_m: float = 0.03  # a range vs the map's geometry (plus 5 % of the range: the rangers' noise)
    beacon_tol_deg: float = 10.0  # a beacon's bearing vs the goal's from the odometry (noise and drift)

    def __post_init__(self) -> None:
        unknown = set(self.skip) - set(SKIPPABLE)
        if unknown:
            raise ValueError(f"cannot skip {sorted(unknown)}: only {sorted(SKIPPABLE)}")


@dataclass
class Check:
    name: str
    ok: bool  # True for a check not run (skipped): it failed nothing, and the table says it was not checked
    detail: str = ""
    rule: str = ""  # the contract's words (docs/hardware-bridge.md), printed under a failed row
    skipped: bool = False


@dataclass
class Motion:
    """What one commanded step produced, as it arrived."""

    step: int
    heading_deg: float
    messages: list[BaseModel] = field(default_factory=list)  # everything, in arrival order
    substeps: list[Scan] = field(default_factory=list)
    times: list[float] = field(default_factory=list)  # arrival of each sub-step scan
    report: StepReport | None = None
    truth: GroundTruth | None = None
    settled: Scan | None = None
    during_hold: int = 0  # sub-step scans that arrived while the first verdict was held back
    stopped_at: int | None = None  # the sub-step the suite answered with stop_retract
    verdicts: list[SafetyVerdict] = field(default_factory=list)  # what the suite answered, in order
    duration_s: float = 0.0  # from the command to the settled scan (or the timeout)

    @property
    def complete(self) -> bool:
        return self.report is not None and self.settled is not None


Decide = Callable[[Scan], SafetyVerdict | None]  # a verdict for a sub-step scan, None: no answer


class Suite:
    """Runs the checks against the body of ``bus.robot``; :meth:`run` returns them (see the module doc)."""

    def __init__(self, bus: Bus, config: ConformanceConfig | None = None):
        self.bus = bus
        self.config = config or ConformanceConfig()
        self.checks: list[Check] = []
        self.routine = EmergencyRoutine(SafetyConfig())
        self._inbox: queue.Queue[tuple[float, BaseModel]] = queue.Queue()
        self._alive: set[str] = set()
        self._alive_changed = threading.Condition()
        for topic in (T.SCAN, T.STEP, T.TRUTH):
            bus.subscribe(topic, lambda msg: self._inbox.put((time.monotonic(), msg)), serial=False)
        self.beacon_readings: list[BeaconReading] = []  # apart: the order checks above are the same with one
        bus.subscribe(T.BEACON, self.beacon_readings.append, serial=False)
        bus.watch_alive(self._on_alive)
        self.info: WorldInfo | None = None
        self.trial = 0
        self.goal: Point2D | None = None
        self.last: Scan | None = None  # the latest settled scan
        self.motions: list[Motion] = []  # every motion driven, for the per-step path check
        self.reset_truths: list[GroundTruth] = []

    # -- plumbing ---------------------------------------------------------------------------
    def _on_alive(self, service: str, alive: bool) -> None:
        with self._alive_changed:
            (self._alive.add if alive else self._alive.discard)(service)
            self._alive_changed.notify_all()

    def _tokens(self) -> set[str]:
        """The services whose liveliness token is up now (a liveliness query: all of them at once)."""
        prefix = self.bus.alive_key("")
        replies = self.bus.session.liveliness().get(self.bus.alive_key("**"), timeout=self.config.reply_timeout_s)
        return {str(r.ok.key_expr)[len(prefix):] for r in replies if r.ok is not None}

    def check(self, name: str, ok: bool, detail: str = "", rule: str = "") -> bool:
        self.checks.append(Check(name, bool(ok), detail, rule))
        return bool(ok)

    def not_checked(self, name: str, why: str) -> None:
        self.checks.append(Check(name, True, why, skipped=True))

    def header(self, step: int = 0, trial: int | None = None) -> Header:
        return Header(robot=self.bus.robot, trial=self.trial if trial is None else trial, step=step,
                      stamp_ns=time.monotonic_ns())

    def _next(self, deadline: float) -> tuple[float, BaseModel] | None:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return None
        try:
            return self._inbox.get(timeout=remaining)
        except queue.Empty:
            return None

    def _drain(self) -> list[BaseModel]:
        out = []
        while True:
            try:
                out.append(self._inbox.get_nowait()[1])
            except queue.Empty:
                return out

    def _query(self, topic, request: BaseModel):
        replies = self.bus.query(topic, request, timeout=self.config.reply_timeout_s)
        return replies[0] if replies else None

    def status(self) -> ServiceStatus | None:
        return self._query(status_topic(self.config.body_service), Empty(header=self.header()))

    def _rejected(self, prefix: str) -> int:
        status = self.status()
        return sum(n for k, n in status.rejected.items() if k.startswith(prefix)) if status else 0

    # -- the suite --------------------------------------------------------------------------
    def run(self) -> list[Check]:
        c = self.config
        if not self._preconditions() or not self._info() or not self._reset():
            return self.checks
        before = self.last
        first = self._drive(0, self.freest_heading(), self.safety, hold=True)
        if not self._motion_checks("commanded step", first, detailed=True):
            return self.checks
        self._odometry_check("commanded step", before, first)
        self._turret_check("commanded step", first.settled)
        self._all_continue(first)
        if self.info.stepping == "lockstep":
            self.check("lockstep: the body waits for each verdict", first.during_hold == 0,
                       f"{first.during_hold} sub-step scans came while verdict 1 was held {c.hold_s} s")
        else:
            self._realtime_checks(first)
        self._stop_retract()
        self._replayed_reset()
        self._stale_commands()
        self._stale_verdict()
        last = self._missed_verdict()
        if last is not None:
            self._resend(last)
        self._beside_a_wall()
        self._path_per_step()
        self._beacon()
        return self.checks

    def _preconditions(self) -> bool:
        c = self.config
        with self._alive_changed:
            self._alive_changed.wait_for(lambda: c.body_service in self._alive, timeout=c.reply_timeout_s)
        time.sleep(c.hold_s)  # the tokens' history may come one by one: give the others a moment
        with self._alive_changed:
            alive = self._tokens() | self._alive
        if not self.check(f"liveliness token alive/{c.body_service}", c.body_service in alive,
                          f"tokens seen: {', '.join(sorted(alive)) or 'none'}"):
            return False
        if not self.check("no safety service on the robot's keys (the suite plays safety)", "safety" not in alive,
                          "stop the safety service first" if "safety" in alive else ""):
            return False
        status = self.status()
        return self.check(f"status query status/{c.body_service}",
                          status is not None and status.service == c.body_service,
                          f"state {status.state}, trial {status.header.trial}" if status else "no reply")

    def _info(self) -> bool:
        info = self._query(T.INFO, Empty(header=self.header()))
        if not self.check("body/info answers a WorldInfo", info is not None, "no reply" if info is None else
                          f"{'simulated' if info.simulated else 'real'} body, world {info.world}, {info.stepping}"):
            return False
        self.info = info
        rangers = [22.5 * i for i in range(16)]
        bumpers = [18.0 * k for k in range(20)]
        layout = (all(abs(a - b) < 1e-6 for a, b in zip(info.sensor_angles_deg, rangers, strict=False))
                  and all(abs(a - b) < 1e-6 for a, b in zip(info.bumper_angles_deg, bumpers, strict=False)))
        self.check("body/info: 16 rangers 22.5 deg apart, 20 bumpers 18 deg apart", layout,
                   f"rangers {info.sensor_angles_deg[:3]}..., bumpers {info.bumper_angles_deg[:3]}...")
        ranges = (0 <= info.sonar_range_m[0] < info.sonar_range_m[1] <= 6.5
                  and 0 <= info.ir_range_m[0] < info.ir_range_m[1] <= 0.6)
        self.check("body/info: sonar within 0-6.5 m, infrared within 0-0.6 m", ranges,
                   f"sonar {info.sonar_range_m}, infrared {info.ir_range_m}")
        self.check("body/info: radius and step", 0 < info.robot_radius_m < 1 and 0 < info.step_m <= 1,
                   f"radius {info.robot_radius_m} m, step {info.step_m} m")
        return True

    def _reset_exchange(self, request: ResetRequest) -> tuple[ResetReply | None, list[BaseModel]]:
        """Send ``request`` to ``body/reset``; its reply and what the body published, in arrival order
        (the reply goes into the same inbox as the scans and truths, on Zenoh's receiving thread)."""
        c = self.config
        self._drain()
        done = threading.Event()

        def on_reply(reply: zenoh.Reply) -> None:
            if reply.ok is None:
                return
            try:
                self._inbox.put((time.monotonic(), decode(ResetReply, reply.ok.payload.to_bytes())))
            except DecodeError:
                pass

        self.bus.session.get(self.bus.key(T.RESET.name), zenoh.handlers.Callback(on_reply, done.set, indirect=False),
                             payload=encode(request), timeout=c.reply_timeout_s)
        arrived: list[BaseModel] = []
        reply: ResetReply | None = None
        deadline = time.monotonic() + c.reply_timeout_s
        # Until the reply and (when it is ok) the settled scan are in; a little longer if the scan came first.
        while reply is None or (reply.ok and not any(isinstance(m, Scan) for m in arrived)):
            got = self._next(min(deadline, time.monotonic() + 0.05))
            if got is None:
                if time.monotonic() >= deadline or (reply is None and done.is_set() and self._inbox.empty()):
                    break
                continue
            arrived.append(got[1])
            if isinstance(got[1], ResetReply) and reply is None:
                reply = got[1]
        return reply, arrived

    def _reset(self) -> bool:
        c = self.config
        status = self.status()
        self.trial = max(self.info.header.trial, status.header.trial if status else 0) + 1
        self.goal = self.info.goal
        settled = self._checked_reset("reset", ResetRequest(header=self.header(), goal=self.goal, seed=c.seed))
        if settled is None:
            return False
        start = self.info.start
        gap = math.hypot(settled.odom.x - start.x, settled.odom.y - start.y)
        turn = abs(wrap_deg(settled.odom.theta_deg - start.theta_deg))
        self.check("reset: odometry = the start pose (odometry frame = world frame at reset)",
                   gap <= c.odom_tol_m and turn <= c.angle_tol_deg, f"{gap:.3f} m, {turn:.2f} deg from the start")
        self._turret_check("reset", settled)
        status = self.status()
        self.check("status reports the trial of the reset", status is not None and status.header.trial == self.trial,
                   f"trial {status.header.trial if status else None}")
        return True

    def _checked_reset(self, what: str, request: ResetRequest) -> Scan | None:
        """Reset the body and check the exchange: answered ok; the reply first; then GroundTruth(t, 0), then
        the settled Scan(t, 0). Returns that scan (None if it never came)."""
        t0 = time.monotonic()
        reply, arrived = self._reset_exchange(request)
        if not self.check(f"body/reset (trial {self.trial}) answers ok", reply is not None and reply.ok,
                          "no reply" if reply is None else (reply.detail or f"{time.monotonic() - t0:.2f} s")):
            return None
        seen = " -> ".join(_label(m) for m in arrived)
        published = [m for m in arrived if not isinstance(m, ResetReply)]
        # Zenoh does not keep a reply and a publication in order on the way (a few in a hundred arrive
        # swapped), so the body's own stamps (one clock) tell which it sent first.
        lead_us = [(m.header.stamp_ns - reply.header.stamp_ns) / 1e3 for m in published]
        self.check(f"{what}: the reply comes first, before the body publishes anything",
                   all(d >= 0 for d in lead_us), "stamped after the reply (us): "
                   + (", ".join(f"{_label(m)} {d:+.0f}" for m, d in zip(published, lead_us, strict=False)) or "nothing"),
                   rule="Reply ResetReply(ok=True), then publish GroundTruth(t, 0, path_m 0) and the settled Scan(t, 0)")
        settled = next((m for m in published if isinstance(m, Scan)), None)
        headers_ok = settled is not None and settled.phase == "settled" and all(
            (m.header.robot, m.header.trial, m.header.step) == (self.bus.robot, self.trial, 0) for m in published)
        self.check(f"{what}: then GroundTruth(t, 0), then the settled Scan(t, 0)",
                   [type(m) for m in published] == [GroundTruth, Scan] and headers_ok, seen or "nothing",
                   rule="after the reply: GroundTruth(t, 0, path_m 0), then the settled Scan(t, 0), every body "
                        "(a real one publishes its odometry as GroundTruth, WorldInfo.simulated = false)")
        self.reset_truths += [m for m in published if isinstance(m, GroundTruth)]
        if settled is not None:
            self.last = settled
        return settled

    # -- motions --------------------------------------------------------------------------------
    def safety(self, scan: Scan) -> SafetyVerdict:
        """Safety's own emergency routine (services.safety.emergency): the robot under test stays safe."""
        return self.routine.verdict(scan, self.header(scan.header.step))

    def freest_heading(self) -> float:
        """The odometry heading of the sonar with the most room, counting its two neighbours."""
        sonar = self.last.sonar_m
        n = len(sonar)
        best = max(range(n), key=lambda i: min(sonar[i - 1], sonar[i], sonar[(i + 1) % n]))
        return float(wrap_deg(self.last.turret_deg + NOMAD.ranger_angles_deg[best]))

    def _drive(self, n: int, heading: float, decide: Decide, *, hold: bool = False,
               before_first: Callable[[], None] | None = None) -> Motion:
        """Command step ``n`` and answer its sub-step scans with ``decide`` until the settled scan."""
        c = self.config
        motion = Motion(n, heading)
        self._drain()
        self.bus.put(T.CMD, MotorCommand(header=self.header(n), heading_deg=heading, distance_m=self.info.step_m))
        t0 = time.monotonic()
        deadline = t0 + c.motion_timeout_s
        held: list[Scan] = []
        hold_until: float | None = None
        while motion.settled is None:
            if hold_until is not None and time.monotonic() >= hold_until:
                for scan in held:
                    self._answer(motion, decide, scan)
                held, hold_until = [], None
            got = self._next(min(deadline, hold_until) if hold_until is not None else deadline)
            if got is None:
                if hold_until is not None:
                    continue
                break
            at, msg = got
            motion.messages.append(msg)
            if isinstance(msg, Scan) and msg.phase == "substep":
                motion.substeps.append(msg)
                motion.times.append(at)
                if len(motion.substeps) == 1 and before_first is not None:
                    before_first()
                if hold and len(motion.substeps) == 1:
                    held, hold_until = [msg], at + c.hold_s
                elif hold_until is not None:
                    held.append(msg)
                    motion.during_hold += 1
                else:
                    self._answer(motion, decide, msg)
            elif isinstance(msg, StepReport) and motion.report is None:
                motion.report = msg
            elif isinstance(msg, GroundTruth) and motion.truth is None:
                motion.truth = msg
            elif isinstance(msg, Scan) and msg.phase == "settled":
                motion.settled = msg
        motion.duration_s = time.monotonic() - t0
        if motion.settled is not None:
            self.last = motion.settled
        self.motions.append(motion)
        return motion

    def _answer(self, motion: Motion, decide: Decide, scan: Scan) -> None:
        if motion.stopped_at is not None:
            return  # the motion was told to stop: nothing more to say
        verdict = decide(scan)
        if verdict is None:
            return
        if verdict.verdict == "stop_retract":
            motion.stopped_at = scan.substep
        motion.verdicts.append(verdict)
        self.bus.put(T.VERDICT, verdict)

    def _motion_checks(self, what: str, m: Motion, *, detailed: bool = False) -> bool:
        """The protocol of one step: one row per rule when ``detailed``, else one row for them all."""
        c = self.config
        if not self.check(f"{what}: StepReport and settled scan within {c.motion_timeout_s:.0f} s", m.complete,
                          f"{m.duration_s:.2f} s" if m.complete else
                          "got " + (" -> ".join(_label(x) for x in m.messages[-6:]) or "nothing")):
            return False
        rules = self._step_rules(m)
        if detailed:
            for name, ok, detail in rules:
                self.check(f"{what}: {name}", ok, detail)
        else:
            failed = [f"{name}: {detail}" for name, ok, detail in rules if not ok]
            self.check(f"{what}: the step follows the protocol (as above)", not failed,
                       "; ".join(failed) or f"{len(m.substeps)} sub-steps, then "
                       f"{' -> '.join(_kind(x) for x in m.messages[len(m.substeps):])}")
        return True

    def _step_rules(self, m: Motion) -> list[tuple[str, bool, str]]:
        c = self.config
        t, n = self.trial, m.step
        rules = []
        kinds = [_kind(x) for x in m.messages]
        k = len(m.substeps)
        tail = ["report", "truth", "settled"]  # GroundTruth from every body: teseo run closes a step on it
        rules.append(("sub-step scans, then StepReport, GroundTruth, settled Scan", kinds == ["substep"] * k + tail,
                      f"{k} sub-steps, then {' -> '.join(kinds[k:])}"))
        numbers = [s.substep for s in m.substeps]
        heads = all((s.header.robot, s.header.trial, s.header.step) == (self.bus.robot, t, n) for s in m.substeps)
        rules.append(("sub-steps numbered 1..K with the command's trial and step",
                      numbers == list(range(1, k + 1)) and heads and k > 0, f"sub-steps {numbers}"))
        r, s = m.report, m.settled
        after = all((x.header.trial, x.header.step) == (t, n + 1) for x in (s, m.truth) if x is not None)
        rules.append(("StepReport(t, n); GroundTruth and settled Scan (t, n + 1)",
                      (r.header.trial, r.header.step) == (t, n) and after and s.phase == "settled",
                      f"report {(r.header.trial, r.header.step)}, settled {(s.header.trial, s.header.step)}"))
        steer = max((abs(wrap_deg(x.odom.theta_deg - m.heading_deg)) for x in (*m.substeps, s)), default=0.0)
        rules.append(("the body steers to the commanded heading (odometry frame)", steer <= c.angle_tol_deg,
                      f"{steer:.2f} deg off {m.heading_deg:.1f}"))
        readings = [v for x in m.substeps for v in (*x.sonar_m, *(i for i in x.ir_m if i < self.info.ir_range_m[1]))]
        clearance = min(readings, default=self.info.sonar_range_m[1])
        rules.append(("StepReport agrees with the scans (sub-steps, clearance, odometry)",
                      r.substeps == k and abs(r.clearance_m - clearance) <= c.odom_tol_m
                      and math.hypot(r.odom.x - s.odom.x, r.odom.y - s.odom.y) <= 1e-6,
                      f"substeps {r.substeps}/{k}, clearance {r.clearance_m:.3f}/{clearance:.3f} m"))
        return rules

    def _odometry_check(self, what: str, before: Scan, m: Motion) -> None:
        c = self.config
        r, s = m.report, m.settled
        net = r.travelled_m - r.retracted_m
        h = math.radians(m.heading_deg)
        dx, dy = s.odom.x - before.odom.x, s.odom.y - before.odom.y
        err = math.hypot(dx - net * math.cos(h), dy - net * math.sin(h))
        self.check(f"{what}: odometry moved travelled - retracted along the heading", err <= c.odom_tol_m,
                   f"{err:.4f} m off (travelled {r.travelled_m:.3f}, retracted {r.retracted_m:.3f})")

    def _turret_check(self, what: str, scan: Scan) -> None:
        bearing = math.degrees(math.atan2(self.goal.y - scan.odom.y, self.goal.x - scan.odom.x))
        off = abs(wrap_deg(scan.turret_deg - bearing))
        self.check(f"{what}: turret points at the goal (sensor 0 along turret_deg)", off <= self.config.turret_tol_deg,
                   f"{off:.2f} deg off")

    def _realtime_checks(self, m: Motion) -> None:
        c = self.config
        self.check("realtime: sub-steps go on while a verdict is outstanding (asynchronous verdicts)",
                   m.during_hold >= 1, f"{m.during_hold} sub-step scans came while verdict 1 was held {c.hold_s} s")
        if len(m.times) >= 3:
            span = m.times[-1] - m.times[0]
            travel = (len(m.times) - 1) * self.info.step_m / max(m.report.substeps, 1)
            speed = travel / span if span > 0 else math.inf
            self.check(f"realtime: sub-steps paced at no more than ~{c.speed_mps} m/s", speed <= 1.5 * c.speed_mps,
                       f"{speed:.2f} m/s over {len(m.times)} sub-steps")

    def _stop_retract(self) -> None:
        c = self.config
        before = self.last

        def stop_at_2(scan: Scan) -> SafetyVerdict:
            if scan.substep == 2:
                return SafetyVerdict(header=self.header(scan.header.step), substep=2, verdict="stop_retract",
                                     retract_m=c.retract_m, reason="conformance: stop at sub-step 2")
            return self.safety(scan)

        m = self._drive(1, self.freest_heading(), stop_at_2)
        if not self._motion_checks("stop_retract", m):
            return
        r = m.report
        lockstep = self.info.stepping == "lockstep"
        where = m.stopped_at == 2 and (len(m.substeps) == 2 if lockstep else len(m.substeps) >= 2)
        self.check("stop_retract at sub-step 2: the motion stops"
                   + (" there" if lockstep else " (asynchronously)"), r.stopped and where,
                   f"stopped={r.stopped}, {len(m.substeps)} sub-steps, travelled {r.travelled_m:.3f} m")
        self.check(f"stop_retract: the body backs up retract_m ({c.retract_m} m)",
                   abs(r.retracted_m - c.retract_m) <= c.odom_tol_m, f"retracted {r.retracted_m:.3f} m")
        self._odometry_check("stop_retract", before, m)
        self._turret_check("stop_retract", m.settled)

    def _replayed_reset(self) -> None:
        reply = self._query(T.RESET, ResetRequest(header=self.header(), goal=self.goal, seed=self.config.seed))
        quiet = self._quiet()
        self.check("a replayed reset of a trial that has moved is refused", reply is not None and not reply.ok
                   and not quiet, "no reply" if reply is None else
                   f"ok={reply.ok} {reply.detail}" + (f"; then {', '.join(map(_label, quiet))}" if quiet else ""))

    def _quiet(self) -> list[BaseModel]:
        """What the body publishes within ``quiet_s`` (nothing, if it stays still)."""
        deadline = time.monotonic() + self.config.quiet_s
        got = []
        while (item := self._next(deadline)) is not None:
            got.append(item[1])
        return got

    def _stale_commands(self) -> None:
        n = self.last.header.step  # the step the body expects next
        before = self._rejected(f"{T.CMD.name}:")
        self._drain()
        for trial, step in ((self.trial, 0), (self.trial, n + 3), (self.trial - 1, n)):
            self.bus.put(T.CMD, MotorCommand(header=self.header(step, trial), heading_deg=self.freest_heading(),
                                             distance_m=self.info.step_m))
        moved = self._quiet()
        counted = self._rejected(f"{T.CMD.name}:") - before
        self.check("stale commands (done, ahead, another trial) move nothing and are counted",
                   not moved and counted == 3, f"{len(moved)} messages after them; body/cmd rejections +{counted}")

    def _stale_verdict(self) -> None:
        n = self.last.header.step
        before_rejected = self._rejected(f"{T.VERDICT.name}:")

        def stale_stop() -> None:
            self.bus.put(T.VERDICT, SafetyVerdict(header=self.header(0), substep=1, verdict="stop_retract",
                                                  retract_m=0.1, reason="conformance: a verdict of step 0"))

        m = self._drive(n, self.freest_heading(), self.safety, before_first=stale_stop)
        if not self._motion_checks("stale verdict", m):
            return
        counted = self._rejected(f"{T.VERDICT.name}:") - before_rejected
        self.check("a stop_retract of an earlier step does not stop the motion in progress",
                   m.report.stopped == (m.stopped_at is not None) and counted >= 1,
                   f"stopped={m.report.stopped}, body/verdict rejections +{counted}")

    def _missed_verdict(self) -> Motion | None:
        n = self.last.header.step
        before = self._rejected(f"{T.VERDICT.name}:missed")
        t0 = time.monotonic()
        m = self._drive(n, self.freest_heading(), lambda scan: None)
        if not self._motion_checks("missed verdict", m):
            return None
        missed = self._rejected(f"{T.VERDICT.name}:missed") - before
        lockstep = self.info.stepping == "lockstep"
        self.check("a missed verdict stops the motion" + (" after that sub-step" if lockstep else ""),
                   m.report.stopped and (len(m.substeps) == 1 or not lockstep) and missed == 1,
                   f"stopped={m.report.stopped} after {len(m.substeps)} sub-steps, {time.monotonic() - t0:.1f} s; "
                   f"body/verdict:missed +{missed}")
        return m

    def _resend(self, m: Motion) -> None:
        """The start of the trial in progress again (a service came back, docs/faults.md): the body
        publishes its last StepReport and settled Scan again, the very same messages."""
        duplicates = self._rejected(f"{T.TRIAL.name}:duplicate")
        self._drain()
        self.bus.put(T.TRIAL, TrialControl(header=self.header(m.settled.header.step), event="start", goal=self.goal,
                                           goal_tolerance_m=max(self.info.goal_tolerance_m, 0.01), max_steps=1000))
        deadline = time.monotonic() + self.config.reply_timeout_s
        again: list[BaseModel] = []
        while not (again and isinstance(again[-1], Scan)) and (got := self._next(deadline)) is not None:
            again.append(got[1])
        counted = self._rejected(f"{T.TRIAL.name}:duplicate") - duplicates
        self.check("the trial's start again: the last StepReport and settled Scan are resent", again == [m.report,
                   m.settled] and counted == 1, (" -> ".join(map(_label, again)) or "nothing")
                   + f"; trial:duplicate +{counted}",
                   rule="A repeated start (TrialControl(start) of the trial in progress): count it trial:duplicate "
                        "and publish the last StepReport and settled Scan of the trial again, the very same "
                        "messages, nothing else (no GroundTruth)")


    # -- the goal beacon (optional: only a body whose WorldInfo declares one) --------------------------
    def _beacon(self) -> None:
        """Every settled Scan(t, n) came with a BeaconReading(t, n); a detection points at the goal."""
        name = "the goal beacon: a BeaconReading with every settled Scan, pointing at the goal when detected"
        if self.info.beacon_range_m is None:
            self.not_checked(name, "the body declares no beacon (WorldInfo.beacon_range_m)")
            return
        time.sleep(self.config.hold_s)  # the last readings may still be on the way
        readings = {(r.header.trial, r.header.step): r for r in list(self.beacon_readings)}
        settled = [m.settled for m in self.motions if m.settled is not None]
        missing = [s for s in settled if (s.header.trial, s.header.step) not in readings]
        wrong = []
        for scan in settled:
            r = readings.get((scan.header.trial, scan.header.step))
            if r is None or not r.detected:
                continue
            d = math.hypot(self.goal.x - scan.odom.x, self.goal.y - scan.odom.y)
            expected = math.degrees(math.atan2(self.goal.y - scan.odom.y, self.goal.x - scan.odom.x)) - scan.odom.theta_deg
            off = abs(wrap_deg(r.bearing_deg - expected))
            if off > self.config.beacon_tol_deg or (r.range_m is not None and abs(r.range_m - d) > 0.1 + 0.1 * d):
                wrong.append(f"step {scan.header.step}: bearing {r.bearing_deg:.1f} (expected {expected:.1f}), "
                             f"range {r.range_m}, goal {d:.2f} m away")
        detected = sum(r.detected for r in readings.values())
        self.check(name, not missing and not wrong,
                   "; ".join([*(f"no reading for step {s.header.step}" for s in missing[:3]), *wrong[:3]])
                   or f"{len(settled)} settled scans, {detected} detections",
                   rule="a body whose goal is a beacon publishes BeaconReading(t, n) with every settled Scan(t, n): "
                        "the goal's bearing relative to the robot's heading (and its range), when detected")

    # -- the motion as a whole, the path, the rangers' origin, the bumpers ------------------------------
    def _all_continue(self, m: Motion) -> None:
        """A motion every sub-step of which was answered ``continue`` covers the commanded distance."""
        r = m.report
        name = "an all-continue motion covers the commanded distance, every sub-step scanned and verdicted"
        rule = ("translate distance_m forward in sub-steps of at most 0.0325 m; after sub-step k publish "
                "Scan(substep k) and wait for (lockstep) or watch for (realtime) its verdict; continue: go on")
        if m.stopped_at is not None or r.collision:
            self.check(name, False, "this motion was not all-continue (safety's routine stopped it at sub-step "
                       f"{m.stopped_at}, collision={r.collision}): give the robot a free step ahead", rule)
            return
        k, answered = len(m.substeps), len(m.verdicts)
        least = substep_count(r.commanded_m, SUBSTEP_MAX_M)
        short = r.commanded_m - r.travelled_m
        ok = (not r.stopped and r.substeps == k == answered and k >= least
              and abs(short) <= self.config.odom_tol_m + 0.02 * r.commanded_m)
        self.check(name, ok, f"{k} sub-step scans ({least}+ owed), {answered} verdicts, stopped={r.stopped}, "
                   f"travelled {r.travelled_m:.3f} of {r.commanded_m:.3f} m", rule)

    def _path_per_step(self) -> None:
        """Each GroundTruth.path_m is that step's own path: what the encoders say it moved, both ways."""
        c = self.config
        rows, bad = [], []
        for truth in self.reset_truths:
            rows.append(f"reset {truth.path_m:.3f}")
            if truth.path_m != 0.0:
                bad.append(f"GroundTruth({truth.header.trial}, 0).path_m {truth.path_m:.3f} at a reset")
        for m in self.motions:
            if not m.complete or m.truth is None:
                continue
            want = m.report.travelled_m + m.report.retracted_m
            rows.append(f"{m.truth.path_m:.3f}/{want:.3f}")
            if abs(m.truth.path_m - want) > c.path_tol_m + 0.03 * want:
                bad.append(f"GroundTruth({m.truth.header.trial}, {m.truth.header.step}).path_m {m.truth.path_m:.3f}, "
                           f"the step moved {want:.3f} m")
        self.check("GroundTruth.path_m is the step's own path (travelled + retracted), not the trial's",
                   bool(rows) and not bad, "; ".join(bad) or "path/moved: " + ", ".join(rows),
                   rule="GroundTruth(t, n + 1).path_m: the true distance step n covered (forward and retraction), "
                        "0 at a reset; never a sum over the trial")

    def _map(self) -> tuple[World | None, str]:
        source = self.config.world or self.info.world
        try:
            return load_world(source), source
        except (WorldError, FileNotFoundError, OSError) as exc:
            return None, (f"no map of world {source!r} ({exc}); pass --world FILE, or --skip ranges contact "
                          "for a body that cannot be put at a pose (a real robot)")

    def _beside_a_wall(self) -> None:
        """A new trial reset at a pose beside a wall of the body's map: the ranges against the geometry; then a
        step into the wall, every sub-step answered continue: bumpers and collision."""
        names = {"ranges": "ranges are measured from the robot's surface (a pose beside a wall, the map's geometry)",
                 "contact": "a contact: the bumpers towards it are pressed, StepReport and GroundTruth say collision"}
        wanted = [key for key in names if key not in self.config.skip]
        for key, name in names.items():
            if key not in wanted:
                self.not_checked(name, f"opted out (skip {key}): {SKIPPABLE[key]}")
        if not wanted:
            return
        world, source = self._map()
        spot = wall_spot(world, WALL_GAP_M, self.info.robot_radius_m) if world is not None else None
        if spot is None:
            for key in wanted:
                self.check(names[key], False, source if world is None else f"world {source!r}: no wall found "
                           "ahead of the start along a free line")
            return
        x, y, heading = spot
        h = math.radians(heading)
        self.trial += 1
        self.goal = Point2D(x=x + 3.0 * math.cos(h), y=y + 3.0 * math.sin(h))  # the turret faces the wall
        settled = self._checked_reset("reset beside a wall", ResetRequest(
            header=self.header(), goal=self.goal, pose=Pose2D(x=x, y=y, theta_deg=heading), seed=self.config.seed))
        if settled is None:
            for key in wanted:
                self.check(names[key], False, "the reset with a pose failed (above)")
            return
        if "ranges" in wanted:
            self._ranges_check(names["ranges"], world, settled, (x, y, heading))
        if "contact" in wanted:
            self._contact_check(names["contact"], settled, heading)

    def _ranges_check(self, name: str, world: World, scan: Scan, pose: tuple[float, float, float]) -> None:
        c, info = self.config, self.info
        off_pose = math.hypot(scan.odom.x - pose[0], scan.odom.y - pose[1])
        expect = expected_ranges(world, pose[:2], scan.turret_deg, info.robot_radius_m)
        bad, seen = [], []
        ir_max, sonar_min, sonar_max = info.ir_range_m[1], info.sonar_range_m[0], info.sonar_range_m[1]
        for i, (want, got) in enumerate(zip(expect["ir"], scan.ir_m, strict=False)):
            if want < ir_max - 0.05:  # within the infrared's reach: it must read the distance from the surface
                seen.append(f"ir{i} {got:.3f}/{want:.3f}")
                if abs(got - want) > c.range_tol_m + 0.05 * want:
                    bad.append(f"infrared {i} reads {got:.3f} m, the wall is {want:.3f} m from the surface")
        for i, (want, got) in enumerate(zip(expect["sonar"], scan.sonar_m, strict=False)):
            # A cone's nearest echo is never farther than its axis hit; no echo (max) may be a lost one.
            if want <= 1.0 and got < sonar_max:
                seen.append(f"sonar{i} {got:.3f}/{want:.3f}")
                if got > max(want, sonar_min) + c.range_tol_m + 0.05 * want:
                    bad.append(f"sonar {i} reads {got:.3f} m, the wall is {want:.3f} m from the surface")
        if off_pose > c.odom_tol_m:
            bad.insert(0, f"odometry {off_pose:.3f} m from the reset's pose")
        self.check(name, bool(seen) and not bad, "; ".join(bad[:3]) or f"{len(seen)} readings: " + ", ".join(seen[:4]),
                   rule="Ranges are measured from the robot's surface (radius 0.225 m), not its centre; sensor i "
                        "looks along turret_deg + 22.5 i")

    def _contact_check(self, name: str, before: Scan, heading: float) -> None:
        c = self.config

        def go_on(scan: Scan) -> SafetyVerdict:
            return SafetyVerdict(header=self.header(scan.header.step), substep=scan.substep, verdict="continue",
                                 reason="conformance: drive into the wall")

        m = self._drive(0, heading, go_on)
        rule = ("a contact stops the translation where it happens (collision); bumper k at odom.theta_deg + 18 k "
                "is true while in contact, in that sub-step's scan and after")
        if not m.complete:
            self.check(name, False, "no StepReport and settled scan: " + " -> ".join(map(_label, m.messages[-6:])),
                       rule)
            return
        r = m.report
        last = m.substeps[-1] if m.substeps else None
        facing = {k for k in range(len(before.bumpers)) if abs(wrap_deg(18.0 * k)) <= 18.0}  # 19, 0, 1
        pressed = {k for k, b in enumerate(last.bumpers) if b} if last is not None else set()
        early = [s.substep for s in m.substeps[:-1] if any(s.bumpers)]
        settled = {k for k, b in enumerate(m.settled.bumpers) if b}
        stopped_short = abs(r.travelled_m - WALL_GAP_M) <= c.odom_tol_m + 0.03 * WALL_GAP_M
        ok = (r.collision and (m.truth is None or m.truth.collision) and bool(pressed & facing)
              and bool(settled & facing) and not early and stopped_short and not r.stopped)
        self.check(name, ok, f"collision={r.collision} (truth {m.truth.collision if m.truth else None}), "
                   f"travelled {r.travelled_m:.3f} of {WALL_GAP_M} m to the wall, bumpers in sub-step "
                   f"{last.substep if last else None}: {sorted(pressed)}, settled: {sorted(settled)}"
                   + (f", pressed before the contact in sub-steps {early}" if early else ""), rule)


def _kind(msg: BaseModel) -> str:
    if isinstance(msg, Scan):
        return msg.phase
    return {StepReport: "report", GroundTruth: "truth"}.get(type(msg), type(msg).__name__)


def _label(msg: BaseModel) -> str:
    h = msg.header
    extra = f" {msg.phase}" + (f" {msg.substep}" if msg.phase == "substep" else "") if isinstance(msg, Scan) else ""
    return f"{type(msg).__name__}({h.trial}, {h.step}{extra})"



def wall_spot(world: World, gap_m: float, radius_m: float) -> tuple[float, float, float] | None:
    """A pose (x, y, heading deg) on a free straight line from the world's start, ``gap_m`` from the robot's
    surface to a wall that the heading meets square on (both rangers see it); the nearest such wall."""
    prims = primitives(world)
    contact = ContactModel(prims, radius_m)
    seen = visibility(world, "ir") & visibility(world, "sonar")
    start = np.array([world.start.x, world.start.y])
    best: tuple[float, tuple[float, float, float]] | None = None
    for deg in range(-180, 180, 5):
        u = np.array([math.cos(math.radians(deg)), math.sin(math.radians(deg))])
        with np.errstate(invalid="ignore"):  # edges parallel to u: the sweep's inf * 0, which it discards
            free = contact.sweep(start, u, 6.0)
        if not gap_m + 0.3 <= free < 6.0:
            continue
        p = start + (free - gap_m) * u
        ahead = ray_distances(prims, seen, p + radius_m * u, u, 6.5)[0]
        if abs(ahead - gap_m) > 1e-6 or contact.clearance(p)[0] < 0.05:  # not square on, or cramped
            continue
        if best is None or free < best[0]:
            best = (free, (float(p[0]), float(p[1]), float(deg)))
    return best[1] if best is not None else None


def expected_ranges(world: World, xy: tuple[float, float], turret_deg: float, radius_m: float) -> dict[str, np.ndarray]:
    """What each ranger's axis meets, measured from the robot's surface (inf: nothing within 6.5 m)."""
    prims = primitives(world)
    angles = np.radians(turret_deg + 22.5 * np.arange(16))
    dirs = np.column_stack([np.cos(angles), np.sin(angles)])
    origins = np.asarray(xy, dtype=float) + radius_m * dirs
    return {ranger: ray_distances(prims, visibility(world, ranger), origins, dirs, 6.5) for ranger in ("sonar", "ir")}


def table(checks: list[Check]) -> str:
    """One row per check (PASS, FAIL, or "not checked" for one the body opted out of); a failed row is
    followed by the contract's rule it broke."""
    width = max((len(c.name) for c in checks), default=10)
    lines = [f"{'check':<{width}}  result       detail", f"{'-' * width}  -----------  ------"]
    for c in checks:
        result = "not checked" if c.skipped else "PASS" if c.ok else "FAIL"
        lines.append(f"{c.name:<{width}}  {result:<11}  {c.detail}")
        if not c.ok and c.rule:
            lines.append(f"{'':<{width}}  {'':<11}  rule: \"{c.rule}\" (docs/hardware-bridge.md)")
    run = [c for c in checks if not c.skipped]
    failed = sum(not c.ok for c in run)
    skipped = len(checks) - len(run)
    lines.append((f"{skipped} not checked; " if skipped else "") + f"{len(run) - failed}/{len(run)} checks passed")
    return "\n".join(lines)


def run(bus: Bus, config: ConformanceConfig | None = None) -> list[Check]:
    return Suite(bus, config).run()
