"""The simulator's Zenoh adapter: the body's side of the control-step protocol (see the common brief).

Contract (keys under ``teseo/<robot>/``):

==================  =========  ==============================================================
``body/reset``      queryable  ResetRequest -> ResetReply; then GroundTruth(t, 0), Scan(t, 0, settled);
                               refused (ok=False) for a trial older than the last reset, or for that
                               trial once it has moved: a replayed reset never moves the robot back
``body/info``       queryable  Empty -> WorldInfo (simulated=True)
``sim/pose``        queryable  Empty -> GroundTruth: the true pose now (sim only, never sensing or learner)
``body/cmd``        consumes   MotorCommand(t, n): executed only if t is the reset trial, n the step
                               of the last settled scan, not executed before, and no motion runs
``body/verdict``    consumes   SafetyVerdict(t, n, k): answers sub-step scan k
``trial``           consumes   TrialControl: to report the trial in the status barrier; the start of
                               the trial in progress again makes it resend its last StepReport and
                               settled Scan (a service came back, docs/faults.md)
``body/scan``       produces   Scan(t, n, substep k) after each sub-step; Scan(t, n+1, settled)
``body/step``       produces   StepReport(t, n) after the motion
``sim/truth``       produces   GroundTruth(t, n+1) after the motion (the runner only)
==================  =========  ==============================================================

Lockstep: after each sub-step scan the command handler waits for that
sub-step's verdict (``verdict_timeout_s``; a miss stops the motion and is
counted as ``body/verdict:missed``). Realtime: sub-steps are paced at the
robot's speed and verdicts are applied when they arrive; at the end of the
motion the body waits for the outstanding ones (same timeout). The command
handler blocks the bus worker during a motion, so verdicts are received on
Zenoh's thread (``serial=False``) into a queue, and commands that arrive
while a motion runs are rejected on arrival (``body/cmd:while_moving``).
"""

from __future__ import annotations

import queue
import time

from runtime.bus import Bus
from schemas import (
    Empty,
    GroundTruth,
    MotorCommand,
    Point2D,
    Pose2D,
    ResetReply,
    ResetRequest,
    SafetyVerdict,
    Scan,
    TrialControl,
    WorldInfo,
)
from schemas import topics as T
from services.node import Node
from services.options import ServiceOptions
from services.robot import NOMAD
from services.simulator.config import SimConfig
from services.simulator.contract import (
    command_rejection,
    leftover_verdict_rejection,
    reset_rejection,
    trial_duplicate,
    verdict_rejection,
)
from services.simulator.core import Body, Reading, trial_seed
from services.simulator.readings import beacon_message, report_message, scan_message, truth_message
from services.simulator.world import WorldError, load_world


class SimulatorNode(Node):
    name = "simulator"

    def __init__(self, bus: Bus, body: Body, *, stepping: str = "lockstep", seed: int = 0, world_source: str = ""):
        super().__init__(bus)
        if stepping not in ("lockstep", "realtime"):
            raise ValueError(f"stepping must be lockstep or realtime, not {stepping!r}")
        self.body = body
        self.stepping = stepping
        self.base_seed = seed
        self.world_source = world_source or body.world.name
        self.timeout_s = body.config.verdict_timeout_s
        self.active_trial: int | None = None  # trial of the last reset
        self.expected_step = 0  # step of the last settled scan: the only command step accepted
        self.ended_trial = 0  # the latest trial whose TrialControl end was seen
        self._verdicts: queue.Queue[SafetyVerdict] = queue.Queue()
        self._moving = False

    def setup(self) -> None:
        self.bus.queryable(T.RESET, self._on_reset)
        self.bus.queryable(T.INFO, self._on_info)
        self.bus.queryable(T.TRUTH_POSE, self._on_truth_pose)
        self.bus.subscribe(T.TRIAL, self._on_trial)
        self.bus.subscribe(T.CMD, self._on_cmd_arrival, serial=False)
        self.bus.subscribe(T.VERDICT, self._verdicts.put, serial=False)

    # -- messages -------------------------------------------------------------------------------
    def _scan(self, trial: int, step: int, reading: Reading, phase: str) -> Scan:
        return scan_message(reading, self.header(trial, step), phase)

    def _truth(self, trial: int, step: int, path_m: float, collision: bool, hit: tuple[str, ...] = ()) -> GroundTruth:
        return truth_message(self.body.true_pose, self.header(trial, step), path_m, collision, hit)

    # -- queries --------------------------------------------------------------------------------
    def _on_reset(self, req: ResetRequest) -> ResetReply:
        trial = req.header.trial
        stale = reset_rejection(self.active_trial, self.expected_step, trial)
        if stale is not None:  # a replayed or late request must not put the robot back mid-trial
            self.bus.reject(T.RESET.name, "stale", stale)
            return ResetReply(header=self.header(trial, 0), ok=False, detail=stale)
        try:
            if req.world and req.world not in (self.world_source, self.body.world.name):
                self.body.load_world(load_world(req.world))
                self.world_source = req.world
            pose = (req.pose.x, req.pose.y, req.pose.theta_deg) if req.pose is not None else None
            seed = req.seed if req.seed is not None else trial_seed(self.base_seed, trial)
            reading = self.body.reset((req.goal.x, req.goal.y), pose, seed)
        except (ValueError, WorldError, FileNotFoundError) as exc:
            return ResetReply(header=self.header(trial, 0), ok=False, detail=str(exc)[:256])
        self.active_trial, self.expected_step = trial, 0
        self.trial = trial
        self.bus.call_soon(self._publish_reset, trial, reading)  # after the reply has gone
        return ResetReply(header=self.header(trial, 0), ok=True)

    def _on_truth_pose(self, req: Empty) -> GroundTruth:
        """Where the body really is (sim only): the pose of the last settled scan, or mid-motion."""
        return self._truth(self.active_trial or 0, self.expected_step, 0.0, False)

    def _publish_reset(self, trial: int, reading: Reading) -> None:
        self.bus.put(T.TRUTH, self._truth(trial, 0, 0.0, False))
        self._last.pop(T.STEP.name, None)  # a StepReport of the trial before is not this trial's
        self._publish_beacon(trial, 0)
        self.publish(T.SCAN, self._scan(trial, 0, reading, "settled"))

    def _publish_beacon(self, trial: int, step: int) -> None:
        """BeaconReading(t, n) with the settled Scan(t, n), when the goal is a beacon (section VIII)."""
        seen = self.body.beacon()
        if seen is not None:
            self.publish(T.BEACON, beacon_message(seen, self.header(trial, step)))

    def _on_info(self, req: Empty) -> WorldInfo:
        w = self.body.world
        return WorldInfo(
            header=self.header(self.trial, 0), simulated=True, world=w.name, robot_radius_m=NOMAD.radius_m,
            step_m=NOMAD.step_m, sensor_angles_deg=NOMAD.ranger_angles_deg.tolist(),
            bumper_angles_deg=NOMAD.bumper_angles_deg.tolist(), sonar_range_m=list(NOMAD.sonar_range_m),
            ir_range_m=list(NOMAD.ir_range_m), start=Pose2D(x=w.start.x, y=w.start.y, theta_deg=w.start.theta_deg),
            goal=Point2D(x=w.goal.x, y=w.goal.y), goal_tolerance_m=w.goal_tolerance, stepping=self.stepping,
            beacon_range_m=self.body.beacon_range_m)

    def _on_trial(self, msg: TrialControl) -> None:
        t = msg.header.trial
        if msg.event == "end":
            self.ended_trial = max(self.ended_trial, t)
        elif trial_duplicate(self.active_trial, self.ended_trial, t):  # repeated for a service that came back
            self.bus.reject(T.TRIAL.name, "duplicate", f"start of trial {t} again: resending")
            self.resend(t)  # the last StepReport and settled Scan (contract.RESENT_TOPICS, docs/faults.md)
        elif t > self.trial:
            self.trial = t  # the runner's barrier; commands still wait for the reset

    # -- commands -------------------------------------------------------------------------------
    def _on_cmd_arrival(self, cmd: MotorCommand) -> None:
        """On Zenoh's thread: a command during a motion is refused at once, the rest go to the worker."""
        if self._moving:
            self.bus.reject(T.CMD.name, "while_moving", f"step {cmd.header.step} during a motion")
            return
        self.bus.call_soon(self._on_cmd, cmd)

    def _on_cmd(self, cmd: MotorCommand) -> None:
        kind = command_rejection(self.active_trial, self.expected_step, cmd.header.trial, cmd.header.step)
        if kind is None and self._moving:
            kind = "while_moving"
        if kind is not None:
            self.bus.reject(T.CMD.name, kind, f"trial {cmd.header.trial} step {cmd.header.step}; body at trial "
                            f"{self.active_trial} step {self.expected_step}")
            return
        self._moving = True
        try:
            self._move(cmd)
        finally:
            self._moving = False
            if self.body.moving:  # a bug interrupted the motion: leave the body usable (the bus logs it)
                self.body.finish()

    def _move(self, cmd: MotorCommand) -> None:
        t, n = cmd.header.trial, cmd.header.step
        self._drain_verdicts(t, n)
        self.body.begin(cmd.heading_deg, cmd.distance_m)
        if self.stepping == "lockstep":
            self._lockstep(t, n)
        else:
            self._realtime(t, n)
        outcome = self.body.finish()
        settled = self.body.scan()
        self.expected_step = n + 1
        self._moving = False  # the settled scan below starts the next step: its command must be accepted
        self.publish(T.STEP, report_message(outcome, self.header(t, n)))
        self.bus.put(T.TRUTH, self._truth(t, n + 1, outcome.path_m, outcome.collision, outcome.hit))
        self._publish_beacon(t, n + 1)
        self.publish(T.SCAN, self._scan(t, n + 1, settled, "settled"))

    def _lockstep(self, t: int, n: int) -> None:
        answered: set[int] = set()
        while not self.body.motion_done:
            reading = self.body.substep()
            k = reading.substep
            self.bus.put(T.SCAN, self._scan(t, n, reading, "substep"))
            verdict = self._next_verdict(t, n, answered, k, time.monotonic() + self.timeout_s)
            if verdict is None:
                self._missed(t, n, k)
                return
            answered.add(k)
            if verdict.verdict == "stop_retract":
                self.body.stop(verdict.retract_m)
                return

    def _realtime(self, t: int, n: int) -> None:
        answered: set[int] = set()
        sent: dict[int, float] = {}  # sub-step -> when its scan was published
        pace = self.body.substep_m / self.body.config.speed_mps
        due = time.monotonic()
        while not self.body.motion_done:
            now = time.monotonic()
            if now < due:
                verdict = self._next_verdict(t, n, answered, len(sent), due)
                if verdict is not None:
                    answered.add(verdict.substep)
                    if verdict.verdict == "stop_retract":
                        self.body.stop(verdict.retract_m)
                        return
                    continue
            late = [k for k, at in sent.items() if k not in answered and time.monotonic() - at > self.timeout_s]
            if late:
                self._missed(t, n, min(late))
                return
            reading = self.body.substep()
            self.bus.put(T.SCAN, self._scan(t, n, reading, "substep"))
            sent[reading.substep] = time.monotonic()
            due = sent[reading.substep] + pace
        # The translation is over; the verdicts still owed may yet stop it (retract) or be missed.
        while len(answered) < len(sent):
            oldest = min(at for k, at in sent.items() if k not in answered)
            verdict = self._next_verdict(t, n, answered, len(sent), oldest + self.timeout_s)
            if verdict is None:
                self._missed(t, n, min(k for k in sent if k not in answered))
                return
            answered.add(verdict.substep)
            if verdict.verdict == "stop_retract":
                self.body.stop(verdict.retract_m)
                return

    def _next_verdict(self, t: int, n: int, answered: set[int], published: int,
                      deadline: float) -> SafetyVerdict | None:
        """The next verdict that answers one of this motion's published sub-steps, or None at the deadline."""
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            try:
                v = self._verdicts.get(timeout=remaining)
            except queue.Empty:
                return None
            kind = verdict_rejection(t, n, answered, published, v.header.trial, v.header.step, v.substep)
            if kind is None:
                return v
            self.bus.reject(T.VERDICT.name, kind, f"trial {v.header.trial} step {v.header.step} substep "
                            f"{v.substep}; motion is trial {t} step {n}")

    def _drain_verdicts(self, t: int, n: int) -> None:
        """Verdicts left over from earlier motions are stale: count them before this motion starts."""
        while True:
            try:
                v = self._verdicts.get_nowait()
            except queue.Empty:
                return
            kind = leftover_verdict_rejection(t, n, v.header.trial, v.header.step, v.substep)
            self.bus.reject(T.VERDICT.name, kind, f"trial {v.header.trial} step {v.header.step}")

    def _missed(self, t: int, n: int, k: int) -> None:
        self.bus.reject(T.VERDICT.name, "missed", f"no verdict for trial {t} step {n} substep {k} within "
                        f"{self.timeout_s} s: motion stopped")
        self.body.stop(0.0)

    def close(self) -> None:
        super().close()
        self.body.close()


def build(bus: Bus, options: ServiceOptions) -> SimulatorNode:
    """The simulator service for ``options`` (world, seed, stepping, gui, noise_scale, extra ``sim.*``)."""
    config = SimConfig.from_extra(options.extra)
    world = load_world(options.world)
    body = Body(world, config, noise_scale=options.noise_scale, seed=options.seed, gui=options.gui)
    return SimulatorNode(bus, body, stepping=options.stepping, seed=options.seed, world_source=options.world)
