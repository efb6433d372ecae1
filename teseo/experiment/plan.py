"""``teseo run``: the learning experiment, end to end over Zenoh, with its outputs and plots.

1. :func:`plan_trials` (pure) turns the options into a list of :class:`TrialSpec`:
   the goal, world, seed and mode of every trial, scenario phases included.
2. :func:`execute` brings up every service (:class:`teseo.experiment.launch.System`, one OS
   process each, or all on one session with ``inproc``), runs the trials one
   after the other with a :class:`TrialRunner` and writes the run folder as it
   goes (:class:`teseo.analysis.run_folder.RunWriter`).
3. :func:`run` then draws the plots (:mod:`teseo.analysis.plots`) and prints a summary.

Scenarios (paper, section VII):

* ``obstacle``: phases "learn" (the world), "obstacle" (``office_corridor_obstacle``: a box on
  the efficient route), "clear" (the world again);
* ``goal-change``: phases "goal A" (the world's goal), "goal B" (``office_corridor_goal2``'s
  goal, same walls), "goal A again".

The learner is told the goal only through TrialControl; the body gets it (for the
turret) and the world to load through ResetRequest.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Annotated, Any, Literal

from pydantic import Field

from runtime.settings import Count, NonNegative, PositiveCount, check_value
from services.options import ServiceOptions
from services.registry import SERVICE_NAMES, check_settings
from teseo.analysis.run_folder import CHECKPOINT, RunWriter, create_run_dir, default_run_dir
from teseo.analysis.tables import Table, plural
from teseo.experiment.book import Clearance, TrialBook, TrialSpec
from teseo.experiment.runner import RunnerConfig, TrialRunner, TrialSink

log = logging.getLogger("teseo.experiment.plan")

SCENARIOS = ("none", "obstacle", "goal-change")
OBSTACLE_WORLD = "office_corridor_obstacle"
GOAL_B_WORLD = "office_corridor_goal2"
#: Trials of the second and third phase of a scenario when --phases is not given.
SCENARIO_DEFAULT_PHASES = {"obstacle": (3, 3), "goal-change": (5, 3)}


@dataclass
class ExperimentConfig:
    """Everything ``teseo run`` needs; every field is a command-line option (see ``teseo run --help``).

    The annotations carry the bounds; a value out of them is a one-line ValueError when the config is made
    (runtime/settings.py), so no folder or process is made for it. ``options`` and ``runner`` are checked by
    their own makers (the command line's types, ``check_settings``)."""

    options: ServiceOptions = field(default_factory=ServiceOptions)  # robot, world, seed, controller, ...
    trials: PositiveCount = 15
    max_steps: PositiveCount | None = None  # None: services.simulator.oracle.step_limit of each trial's world
    out: str | None = None  # None: a new runs/<timestamp>-<world>-s<seed> folder
    runs_dir: str = "runs"
    inproc: bool = False
    scenario: Literal["none", "obstacle", "goal-change"] = "none"
    #: trials per scenario phase; None: (trials, *SCENARIO_DEFAULT_PHASES)
    phases: tuple[Count, Count, Count] | None = None
    obstacle_world: str = OBSTACLE_WORLD
    goal_world: str = GOAL_B_WORLD
    mode: Literal["learn", "greedy"] = "learn"
    plots: bool = True
    profile: str = "local"  # Zenoh profile (runtime/deploy/, or a path)
    port: Annotated[int, Field(ge=0, le=65535)] | None = None
    services: tuple[str, ...] = SERVICE_NAMES
    respawn: bool = True
    alive_timeout_s: NonNegative = 60.0
    runner: RunnerConfig = field(default_factory=RunnerConfig)
    record: bool = False  # every message on teseo/<robot>/** into recording.mcap (teseo.tools.playback)
    record_json: bool = False  # and a JSON copy of each, for Foxglove
    #: stream the recording's Foxglove channels on a Foxglove WebSocket server on this port (teseo.tools.foxglove_live)
    foxglove_port: Annotated[int, Field(ge=0, le=65535)] | None = None
    foxglove_host: str = "127.0.0.1"

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if f.name not in ("options", "runner"):
                object.__setattr__(self, f.name, check_value(type(self), f.name, getattr(self, f.name),
                                                              f.name, "run"))

    def to_dict(self) -> dict:
        out = dataclasses.asdict(self)
        out["options"] = self.options.to_dict()
        return out


@dataclass
class RunResult:
    out: Path
    trials: list[dict]
    wall_s: float  # start-up included
    startup_s: float  # until every service was alive
    service_status: dict = field(default_factory=dict)

    @property
    def steps(self) -> int:
        return sum(t["steps"] for t in self.trials)

    @property
    def aborted(self) -> int:
        return sum(1 for t in self.trials if t["reason"] == "aborted")


# -- the plan (pure) ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Phase:
    label: str
    trials: int
    world: str  # bundled name or path: what the body is reset into
    goal_world: str  # the world whose goal the trials go to


def scenario_phases(config: ExperimentConfig) -> list[Phase]:
    base = config.options.world
    if config.scenario == "none":
        return [Phase("learn" if config.mode == "learn" else config.mode, config.trials, base, base)]
    if config.scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {config.scenario!r}; known: {', '.join(SCENARIOS)}")
    counts = config.phases or (config.trials, *SCENARIO_DEFAULT_PHASES[config.scenario])
    if len(counts) != 3 or min(counts) < 0 or sum(counts) < 1:
        raise ValueError(f"--phases needs 3 trial counts (first phase, switch, back), not {counts}")
    if config.scenario == "obstacle":
        specs = [("learn", base, base), ("obstacle", config.obstacle_world, config.obstacle_world),
                 ("clear", base, base)]
    else:
        specs = [("goal A", base, base), ("goal B", base, config.goal_world), ("goal A again", base, base)]
    return [Phase(label, n, world, goal) for (label, world, goal), n in zip(specs, counts, strict=True)]


def plan_trials(config: ExperimentConfig, worlds: Callable[[str], Any] | None = None,
                oracle: Callable[[Any], float] | None = None) -> list[TrialSpec]:
    """Every trial of the run, numbered from 1. ``worlds`` loads a world, ``oracle`` measures it (and so
    sets the step limit when ``config.max_steps`` is None: services.simulator.oracle.step_limit_for)."""
    from services.simulator.beacon import beacon_range
    from services.simulator.config import SimConfig
    from services.simulator.core import trial_seed
    from services.simulator.oracle import step_limit_for

    beacon_m = SimConfig.from_extra(config.options.extra).beacon_range_m
    worlds = worlds or _load_world
    oracle = oracle or _oracle_length
    options = config.options
    scenario = config.scenario != "none"
    plan, t = [], 1
    for phase in scenario_phases(config):
        world = worlds(phase.world)
        goal_world = worlds(phase.goal_world)
        goal = (goal_world.goal.x, goal_world.goal.y)
        target = world if goal_world is world else world.model_copy(update={"goal": goal_world.goal})
        length = oracle(target)
        for _ in range(phase.trials):
            plan.append(TrialSpec(trial=t, goal=goal, goal_tolerance_m=world.goal_tolerance,
                                  max_steps=config.max_steps or step_limit_for(length), mode=config.mode,
                                  seed=trial_seed(options.seed, t), world=phase.world if scenario else None,
                                  phase=phase.label, world_name=world.name, oracle_length_m=length,
                                  controller=options.controller, beacon=beacon_range(world, beacon_m) is not None))
            t += 1
    return plan


_WORLDS: dict[str, Any] = {}


def _load_world(name: str):
    from services.simulator.world import load_world

    if name not in _WORLDS:
        _WORLDS[name] = load_world(name)
    return _WORLDS[name]


def _oracle_length(world) -> float | None:
    from services.simulator.oracle import OracleError, oracle_length_m

    try:
        return oracle_length_m(world)
    except OracleError as exc:
        log.warning("no oracle length: %s", exc)
        return None


def clearance_function(world) -> Clearance:
    """True gap between the robot's body at (x, y) and the nearest obstacle of ``world``."""
    import numpy as np

    from services.robot import NOMAD
    from services.simulator.geometry import ContactModel
    from services.simulator.world import primitives

    model = ContactModel(primitives(world), NOMAD.radius_m)
    return lambda x, y: float(model.clearance(np.array([x, y], dtype=float))[0])


def clearance_for_spec(base_world: str) -> Callable[[TrialSpec], Clearance]:
    cache: dict[str, Clearance] = {}

    def get(spec: TrialSpec) -> Clearance:
        name = spec.world or base_world
        if name not in cache:
            cache[name] = clearance_function(_load_world(name))
        return cache[name]

    return get


# -- progress for a person ------------------------------------------------------------------------

class Progress:
    """What a person watching ``teseo run`` sees.

    Stdout a terminal: two tqdm bars, over the trials (with the ETA) and within the trial (steps, path so
    far), with the per-trial table (:data:`TRIAL_TABLE`, a header first) and the log lines written above
    them (``tqdm.write``; :meth:`logging` redirects the log through it, so no line breaks a bar). tqdm
    rather than rich: it was a dependency already (``teseo suite``), is small, and draws on any terminal.
    Elsewhere (a file, a pipe, CI): one plain :func:`trial_line` per trial on ``out``, and a plain step
    line every ``every`` steps on ``err``."""

    def __init__(self, total: int, *, out: IO[str] | None = None, err: IO[str] | None = None, every: int = 50,
                 quiet: bool = False, tty: bool | None = None):
        self.total = total
        self.out = out or sys.stdout
        self.err = err or sys.stderr
        self.tty = (hasattr(self.out, "isatty") and self.out.isatty()) if tty is None else tty
        self.every = every
        self.quiet = quiet
        self._shown: object = -1
        self._trials = None  # tqdm bars, made when the first step comes
        self._steps = None
        self._rows = 0

    def _bars(self, spec: TrialSpec):
        from tqdm import tqdm

        if self._trials is None:
            self._trials = tqdm(total=self.total, desc="trials", unit="trial", file=self.out, position=0,
                                dynamic_ncols=True, bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} "
                                                               "[{elapsed}<{remaining}]")
        if self._steps is None:
            self._steps = tqdm(total=spec.max_steps, desc=f"trial {spec.trial}", unit="step", file=self.out,
                               position=1, leave=False, dynamic_ncols=True)
        return self._steps

    def step(self, book: TrialBook) -> None:
        n = book.steps
        shown = (n, book.path_m) if self.tty else n  # on a terminal, also redraw when the path catches up
        if self.quiet or shown == self._shown:
            return
        self._shown = shown
        spec = book.spec
        if self.tty:
            bar = self._bars(spec)
            bar.n = min(n, spec.max_steps)
            bar.set_postfix_str(f"path {book.path_m:.2f} m", refresh=False)
            bar.refresh()
        elif n and n % self.every == 0:
            self.err.write(f"  trial {spec.trial}: step {n}/{spec.max_steps}, path {book.path_m:.2f} m\n")
            self.err.flush()

    def trial_done(self, rec: dict) -> None:
        self._shown = -1
        if self.quiet:
            return
        if not self.tty:
            print(trial_line(rec, self.total), file=self.out, flush=True)
            return
        from tqdm import tqdm

        if self._steps is not None:
            self._steps.close()
            self._steps = None
        lines = ([TRIAL_TABLE.header()] if self._rows == 0 else []) + [TRIAL_TABLE.row(trial_row(rec))]
        for line in lines:
            tqdm.write(line, file=self.out)
        self._rows += 1
        if self._trials is not None:
            self._trials.update(1)

    def close(self) -> None:
        for bar in (self._steps, self._trials):
            if bar is not None:
                bar.close()
        self._steps = self._trials = None

    def logging(self):
        """A context in which log lines go through ``tqdm.write`` on a terminal (no broken bar)."""
        import contextlib

        if not self.tty or self.quiet:
            return contextlib.nullcontext()
        from tqdm.contrib.logging import logging_redirect_tqdm

        return logging_redirect_tqdm()


#: The per-trial table on a terminal: one row per trial under a header.
TRIAL_TABLE = Table([("trial", 5), ("phase", 8), ("reason", 10), ("steps", 5), ("path m", 6), ("x oracle", 5),
                     ("coll", 4), ("stops", 5), ("reflex", 6), ("modules", 7), ("exemplars", 9),
                     ("clear m", 7), ("wall s", 6)], left=("phase", "reason"))


def trial_row(rec: dict) -> list:
    """The :data:`TRIAL_TABLE` cells of a trial record."""
    steps = rec["steps"]
    clear = rec.get("min_clearance_m")
    return [str(rec["trial"]), rec.get("phase") or "", rec["reason"], str(steps), f"{rec['path_length_m']:.2f}",
            f"{rec['path_ratio']:.2f}" if rec.get("path_ratio") else "-", str(rec["collisions"]),
            str(rec["emergency_stops"]), f"{100.0 * rec['reflex_steps'] / steps if steps else 0.0:.0f}%",
            str(rec["modules"]), str(rec["exemplars"]), "-" if clear is None else f"{clear:.2f}",
            f"{rec['wall_s']:.1f}"]


def trial_line(rec: dict, total: int | None = None) -> str:
    """``trial  3/15 goal   142 steps  path 12.41 m (1.28x oracle 9.70)  coll 1  stops 2  reflex 23% ...``."""
    steps = rec["steps"]
    ratio = f" ({rec['path_ratio']:.2f}x oracle {rec['oracle_length_m']:.2f})" if rec.get("path_ratio") else ""
    reflex = 100.0 * rec["reflex_steps"] / steps if steps else 0.0
    of = f"/{total}" if total else ""
    phase = f" [{rec['phase']}]" if rec.get("phase") not in ("", "learn", None) else ""
    clear = rec.get("min_clearance_m")
    return (f"trial {rec['trial']:>3}{of}{phase} {rec['reason']:<10} {steps:>4} steps  "
            f"path {rec['path_length_m']:6.2f} m{ratio}  collisions {rec['collisions']}  "
            f"stops {rec['emergency_stops']}  reflex {reflex:3.0f}%  "
            f"modules {rec['modules']} exemplars {rec['exemplars']}  "
            f"min clearance {clear if clear is None else f'{clear:.2f}'} m  {rec['wall_s']:.1f} s")


def summary_lines(result: RunResult) -> list[str]:
    trials = result.trials
    if not trials:
        return [f"no trial completed; output in {result.out}"]
    reached = sum(t["reached"] for t in trials)
    first, last = trials[0], trials[-1]

    def describe(t: dict) -> str:
        ratio = f" ({t['path_ratio']:.2f}x)" if t.get("path_ratio") else ""
        return f"{t['path_length_m']:.2f} m{ratio} in trial {t['trial']}"

    collided = [t["trial"] for t in trials if t["collisions"]]
    trial_s = sum(t["wall_s"] for t in trials)
    reaching = [t for t in trials if t["reached"]]
    best = f"; best {describe(min(reaching, key=lambda t: t['path_ratio'] or math.inf))}" if reaching else ""
    lines = [f"{reached}/{plural(len(trials), 'trial')} reached the goal"
             + (f", {result.aborted} aborted" if result.aborted else ""),
             f"path {describe(first)} -> {describe(last)}{best}",
             f"collisions {sum(t['collisions'] for t in trials)}"
             + (f" (trials {', '.join(map(str, collided))})" if collided else ""),
             (f"{result.steps} steps in {trial_s:.1f} s of trials ({result.steps / trial_s if trial_s else 0:.1f} "
              f"steps/s); {result.wall_s:.1f} s in all, start-up {result.startup_s:.1f} s"),
             f"results in {result.out}"]
    return lines


# -- running ---------------------------------------------------------------------------------------

def execute(config: ExperimentConfig, plan: Sequence[TrialSpec], writer: RunWriter,
            progress: Progress | None = None) -> RunResult:
    """Bring up the services, run ``plan`` and write every record; the services are stopped on return."""
    from teseo.experiment.launch import System

    progress = progress or Progress(len(plan), quiet=True)
    t0 = time.monotonic()
    records: list[dict] = []
    status: dict = {}
    startup = 0.0
    with System(config.options, inproc=config.inproc, services=config.services, port=config.port,
                respawn=config.respawn, config=config.profile) as system, _recorder(config, system, writer, plan):
        system.wait_alive(config.alive_timeout_s)
        startup = time.monotonic() - t0
        log.info("services up in %.1f s (%s)", startup, "in-process" if config.inproc else "multi-process")
        runner = TrialRunner(system.bus, config.runner, clearance_for_spec(config.options.world))
        barrier = tuple(name for name in config.runner.barrier_services if name in system.names)
        runner.config = dataclasses.replace(config.runner, barrier_services=barrier)
        sink = TrialSink(trajectory_row=lambda spec, row: writer.trajectory_row(spec.trial, row),
                         step_record=writer.steps.write, progress=progress.step)
        try:
            for spec in plan:
                record = runner.run_trial(spec, sink)
                writer.trials.write(record)
                records.append(record)
                progress.trial_done(record)
        finally:
            progress.close()
        if records:
            runner.settle(records[-1]["trial"])  # every service has handled the last end (final checkpoint)
        status = runner.service_status(system.names)
        writer.write_services(status)
    return RunResult(writer.path, records, time.monotonic() - t0, startup, status)


def _recorder(config: ExperimentConfig, system, writer: RunWriter, plan: Sequence[TrialSpec] = ()):
    """A :class:`teseo.tools.recorder.Recorder` of the robot's keys into the run folder and/or onto a live Foxglove
    server, or a no-op context."""
    import contextlib

    if not (config.record or config.record_json or config.foxglove_port is not None):
        return contextlib.nullcontext()
    from teseo.tools.recorder import RECORDING_NAME, Recorder

    worlds = {spec.trial: spec.world or config.options.world for spec in plan}
    live = None
    if config.foxglove_port is not None:
        from teseo.tools.foxglove_live import LiveServer

        live = LiveServer(config.foxglove_port, config.foxglove_host)
        print(f"Foxglove: connect to {live.url}", file=sys.stderr, flush=True)
    path = writer.path / RECORDING_NAME if config.record or config.record_json else None
    return Recorder(system.session, path, robot=config.options.robot, json_copies=config.record_json,
                    metadata={"run": str(writer.path)}, live=live,
                    world_for_trial=lambda trial: _load_world(worlds.get(trial, config.options.world)))


def _git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], check=False, capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).resolve().parent)
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def prepare_out(config: ExperimentConfig, label: str) -> Path:
    out = Path(config.out) if config.out else default_run_dir(config.runs_dir, label)
    return create_run_dir(out)


def run_config_record(config: ExperimentConfig, plan: Sequence[TrialSpec], out: Path,
                      command: Sequence[str] | None = None) -> dict:
    return {"command": list(command) if command is not None else sys.argv, "out": str(out),
            "config": config.to_dict(), "plan": [dataclasses.asdict(spec) for spec in plan],
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "git_commit": _git_commit(),
            "python": platform.python_version(), "host": platform.node()}


def run(config: ExperimentConfig, *, out: IO[str] | None = None, err: IO[str] | None = None,
        quiet: bool = False, command: Sequence[str] | None = None) -> RunResult:
    """The whole experiment: plan, run folder, services, trials, plots, summary."""
    t0 = time.monotonic()
    plan = plan_trials(config)
    opts = config.options
    check_settings(opts.extra, config.services)  # a bad --extra stops here, before a folder or a process exists
    label = f"{Path(opts.world).stem}-s{opts.seed}" + (f"-{config.scenario}" if config.scenario != "none" else "") \
        + (f"-{opts.controller}" if opts.controller != "teseo" else "")
    folder = prepare_out(config, label)
    if opts.checkpoint_dir is None:
        config = dataclasses.replace(config, options=dataclasses.replace(opts, checkpoint_dir=str(folder / CHECKPOINT)))
    progress = Progress(len(plan), out=out, err=err, quiet=quiet)
    with RunWriter(folder) as writer:
        writer.write_config(run_config_record(config, plan, folder, command))
        if not quiet:
            print(f"teseo run: {plural(len(plan), 'trial')} on {opts.world} (seed {opts.seed}, controller {opts.controller}, "
                  f"{'in-process' if config.inproc else 'multi-process'}) -> {folder}", file=out or sys.stdout,
                  flush=True)
        with progress.logging():
            result = execute(config, plan, writer, progress)
    result.wall_s = time.monotonic() - t0
    _write_summary(result)
    if config.plots:
        from teseo.analysis import plots

        try:
            for path in plots.plot_run(folder):
                log.info("wrote %s", path)
        except Exception:  # the run is on disk: a plotting failure must not lose it (`teseo plot DIR` redoes it)
            log.exception("plotting failed; redo with `teseo plot %s`", folder)
    if not quiet:
        for line in summary_lines(result):
            print(line, file=out or sys.stdout, flush=True)
    return result


def _write_summary(result: RunResult) -> None:
    import json

    trial_s = sum(t["wall_s"] for t in result.trials)
    summary = {"trials": len(result.trials), "reached": sum(t["reached"] for t in result.trials),
               "aborted": result.aborted, "steps": result.steps, "wall_s": result.wall_s,
               "startup_s": result.startup_s, "trials_wall_s": trial_s,
               "steps_per_s": result.steps / trial_s if trial_s else None}
    (result.out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")


# -- the command line ---------------------------------------------------------------------------------
