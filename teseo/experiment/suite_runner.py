"""``teseo suite``: the learner (or a baseline) over every world × seed of a suite, without Zenoh.

One **job** is one world × one seed: all its trials in order, with one learner, on
:class:`services.local_robot.LocalRobot` -- the very cores and seeds of ``teseo run --seed S``, as
``bench/learning_results.py`` runs them. The pieces, each usable alone:

* :func:`parse_seeds`, :func:`parse_setting_arg`, :func:`resolve_worlds` and :func:`plan` turn the
  command line into a :class:`Plan` (a :class:`SuiteError` for bad input, before anything is written);
* :func:`run_job` (picklable, top level) runs one :class:`Job` anywhere -- this process, a
  multiprocessing worker or a Dask worker -- and returns its rows;
* :func:`execute` runs the jobs in this process, a Pool or on a Dask scheduler, handing each job's rows
  to a callback as it finishes;
* :class:`SuiteDir` owns ``DIR/suite.jsonl`` (rows appended and flushed per job, sorted at the end) and
  ``DIR/summary.json``;
* the per-world table of the rows is :mod:`teseo.analysis.suite_tables`.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import signal
import subprocess
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from runtime.settings import parse_setting
from services.learner.config import LearnerConfig
from services.learner.core import Learner
from services.local_robot import LocalRobot, run_learning_trial
from services.simulator.config import SimConfig
from services.simulator.oracle import oracle_length_m, reachable, step_limit
from services.simulator.world import World, WorldError, load_world
from teseo.analysis.suite_tables import ROWS_FILE, SUMMARY_FILE, summaries

#: "teseo": the learner as configured (LearnerConfig()); "paper": the paper's (LearnerConfig.paper(): every
#: mechanism of ours off); the baselines
LEARNERS = ("teseo", "paper")
CONTROLLERS = (*LEARNERS, "reflexes", "apf", "vfh")


class SuiteError(ValueError):
    """Bad input to a suite (a world, a seed range, a setting, a folder): a one-line message."""


def default_max_steps(world: World) -> int:
    """The step limit of a trial in ``world`` when none is given: :func:`services.simulator.oracle.step_limit`,
    ten times the oracle in steps and at least 400 (``teseo run``'s default too)."""
    return step_limit(world)


def parse_seeds(text: str) -> list[int]:
    """``"0-9"``, ``"4"`` or ``"1,3,8"`` (parts may be ranges: ``"0-4,9"``) -> the seeds, each >= 0, in order,
    no repeats; a ValueError naming the bad part otherwise."""
    seeds: list[int] = []
    for part in text.split(","):
        low, dash, high = part.strip().partition("-")
        try:
            a = int(low)
            b = int(high) if dash else a
        except ValueError:
            raise ValueError(f"{text!r} is not a seed range (A-B, A or A,B,C of integers >= 0)") from None
        if a < 0 or b < a:
            raise ValueError(f"seed range {part.strip()!r} is empty or negative (A-B needs 0 <= A <= B)")
        seeds += [s for s in range(a, b + 1) if s not in seeds]
    return seeds


def checked_setting(text: str, apply: Callable[[dict], object]) -> tuple[str, Any]:
    """``KEY=VALUE`` as a setting that ``apply`` accepts (the value read by :func:`runtime.settings.parse_setting`),
    checked now: an unknown key is the user's error, not a worker's. A ValueError otherwise."""
    key, sep, raw = text.partition("=")
    if not sep or not key:
        raise ValueError(f"{text!r} is not KEY=VALUE")
    value = parse_setting(raw)
    apply({key: value})
    return key, value


def learner_setting(text: str, prefix: str = "") -> tuple[str, Any]:
    """A learner setting ``KEY=VALUE`` (``reflex.<key>`` for the reflexes), checked on :class:`LearnerConfig`
    (``prefix``: how the key was written, for the error)."""
    return checked_setting(text, lambda d: LearnerConfig().with_overrides(d, prefix))


def sim_setting(text: str, prefix: str = "") -> tuple[str, Any]:
    """A simulator setting ``KEY=VALUE``, checked on :class:`SimConfig`."""
    return checked_setting(text, lambda d: SimConfig().with_overrides(d, prefix))


def parse_setting_arg(text: str) -> tuple[str, str, Any]:
    """One ``--set``: ``sim.<key>=V`` is a simulator setting, ``learner.<key>=V`` or a bare ``<key>=V`` a
    learner one (as ``teseo run --extra`` and ``bench/learning_results.py --set`` write them) ->
    ``(target, key, value)``, target ``"learner"`` or ``"sim"``."""
    for target, prefix, check in (("sim", "sim.", sim_setting), ("learner", "learner.", learner_setting)):
        if text.startswith(prefix):
            return (target, *check(text[len(prefix):], prefix))
    return ("learner", *learner_setting(text))


def resolve_worlds(specs: Sequence[str]) -> list[tuple[str, World]]:
    """Every ``--world``: a bundled name, a world JSON file or a folder of them (its ``*.json``, sorted) ->
    ``(source, world)`` in order; a SuiteError for a world that does not load or a name met twice."""
    out: list[tuple[str, World]] = []
    for spec in specs:
        path = Path(spec)
        sources = sorted(str(p) for p in path.glob("*.json")) if path.is_dir() else [spec]
        if not sources:
            raise SuiteError(f"world folder {spec} holds no *.json file")
        for source in sources:
            try:
                out.append((source, load_world(source)))
            except (OSError, WorldError) as exc:  # missing, unreadable or invalid
                raise SuiteError(str(exc).strip("'\"")) from None
    seen: dict[str, str] = {}
    for source, world in out:
        if world.name in seen:
            raise SuiteError(f"two worlds named {world.name!r}: {seen[world.name]} and {source} (rows are keyed "
                             "by the world's name)")
        seen[world.name] = source
    return out


# -- the plan and its jobs -------------------------------------------------------------------------------
@dataclass(frozen=True)
class Job:
    """One world × one seed: ``trials`` trials in order with one learner (or baseline controller)."""

    world: World
    seed: int
    trials: int
    max_steps: int
    controller: str = "teseo"
    noise_scale: float = 1.0
    learner: tuple[tuple[str, Any], ...] = ()  # LearnerConfig overrides
    sim: tuple[tuple[str, Any], ...] = ()  # SimConfig overrides

    @property
    def key(self) -> tuple[str, int]:
        return self.world.name, self.seed


@dataclass
class Plan:
    """A checked suite: the worlds, seeds, and what every job does."""

    worlds: list[tuple[str, World]]
    seeds: list[int]
    trials: int
    max_steps: int | None = None  # None: default_max_steps(world) for each world
    controller: str = "teseo"
    noise_scale: float = 1.0
    learner: dict[str, Any] = field(default_factory=dict)
    sim: dict[str, Any] = field(default_factory=dict)

    def steps_for(self, world: World) -> int:
        return self.max_steps if self.max_steps is not None else default_max_steps(world)

    def jobs(self) -> list[Job]:
        """Every world × seed, worlds in the order given, seeds ascending (the order of the rows)."""
        return [Job(world, seed, self.trials, self.steps_for(world), self.controller, self.noise_scale,
                    tuple(self.learner.items()), tuple(self.sim.items()))
                for _, world in self.worlds for seed in self.seeds]

    def settings(self) -> dict:
        """What shapes a row besides its world and seed (a resumed folder must have been made with the same)."""
        return {"controller": self.controller, "trials": self.trials, "max_steps": self.max_steps,
                "noise_scale": self.noise_scale, "overrides": {"learner": self.learner, "sim": self.sim}}

    def order(self) -> dict[str, int]:
        """The rank of each world's name, for sorting rows."""
        return {world.name: i for i, (_, world) in enumerate(self.worlds)}


def setting_overrides(texts: Sequence[str]) -> dict[str, dict[str, Any]]:
    """``--set`` texts -> ``{"learner": {...}, "sim": {...}}`` (:func:`parse_setting_arg`); a SuiteError naming
    the bad one."""
    overrides: dict[str, dict[str, Any]] = {"learner": {}, "sim": {}}
    for text in texts:
        try:
            target, key, value = parse_setting_arg(text)
        except ValueError as exc:
            raise SuiteError(f"--set {text}: {exc}") from None
        overrides[target][key] = value
    return overrides


def plan(worlds: Sequence[str], seeds: str, trials: int, *, max_steps: int | None = None,
         controller: str = "teseo", noise_scale: float = 1.0, settings: Sequence[str] = ()) -> Plan:
    """The command line's values, checked -> a :class:`Plan`; a SuiteError (one line) for any bad one."""
    if controller not in CONTROLLERS:
        raise SuiteError(f"unknown controller {controller!r}; choose one of {', '.join(CONTROLLERS)}")
    try:
        seed_list = parse_seeds(seeds)
    except ValueError as exc:
        raise SuiteError(str(exc)) from None
    if trials < 1:
        raise SuiteError(f"--trials {trials}: a job needs at least one trial")
    if max_steps is not None and max_steps < 1:
        raise SuiteError(f"--max-steps {max_steps}: a trial needs at least one step")
    if not noise_scale >= 0 or noise_scale == float("inf"):
        raise SuiteError(f"--noise-scale {noise_scale}: a finite number >= 0")
    overrides = setting_overrides(settings)
    if controller not in LEARNERS and any(overrides.values()):
        # run_controller builds its robot and controller with their defaults: a setting would be ignored
        raise SuiteError(f"--set applies to --controller teseo or paper only (the baseline {controller!r} runs with "
                         "its frozen defaults)")
    if not worlds:
        raise SuiteError("no --world given")
    return Plan(resolve_worlds(worlds), seed_list, trials, max_steps, controller, noise_scale,
                overrides["learner"], overrides["sim"])


# -- running a job ---------------------------------------------------------------------------------------
def learner_config(controller: str, overrides: dict) -> LearnerConfig:
    """A suite job's learner: ``LearnerConfig()`` ("teseo") or ``LearnerConfig.paper()``, with the ``--set``
    overrides."""
    return (LearnerConfig.paper() if controller == "paper" else LearnerConfig()).with_overrides(overrides)


def configs_from_settings(texts: Sequence[str]) -> tuple[LearnerConfig, SimConfig]:
    """The default learner's and the simulator's configuration with ``--set KEY=VALUE`` texts applied
    (``sim.KEY=VALUE`` for the simulator), as ``teseo suite --set`` applies them: for the diagnosis scripts."""
    overrides = setting_overrides(texts)
    return learner_config("teseo", overrides["learner"]), SimConfig().with_overrides(overrides["sim"])


def run_learner_seed(world: World | str, seed: int, trials: int, max_steps: int | None, noise_scale: float = 1.0,
                     config: LearnerConfig | None = None, sim: SimConfig | None = None,
                     on_step: Callable[..., None] | None = None, on_observe: Callable[..., None] | None = None,
                     on_learner: Callable[[Learner], None] | None = None) -> list[dict]:
    """One seed's trials of the learner core on :class:`LocalRobot`, as ``teseo run --seed S`` runs them; a
    row per trial: world, controller, seed, trial, every key of :func:`run_learning_trial`, the oracle's
    length, ``ratio`` (path / oracle) and the network's size after the trial. ``max_steps`` None: the
    world's :func:`default_max_steps`. If given, ``on_step(trial, decision, step)`` sees every step,
    ``on_observe(trial, observation)`` every observation before the learner does, and ``on_learner(learner)``
    the learner once, before the first trial (bench/map_trace.py reads its map at a step)."""
    world = load_world(world) if isinstance(world, str) else world
    oracle = oracle_length_m(world)
    max_steps = max_steps if max_steps is not None else default_max_steps(world)
    robot = LocalRobot(world, seed=seed, noise_scale=noise_scale, sim=sim)
    learner = Learner(config, rng=np.random.default_rng(seed))
    if on_learner is not None:
        on_learner(learner)
    rows = []
    try:
        for trial in range(1, trials + 1):
            row = run_learning_trial(robot, learner, trial, max_steps, seed,
                                     on_step=None if on_step is None else functools.partial(on_step, trial),
                                     on_observe=None if on_observe is None else functools.partial(on_observe, trial))
            rows.append({"world": world.name, "controller": "teseo", "seed": seed, "trial": trial, **row,
                         "oracle_length_m": oracle, "ratio": row["path_length_m"] / oracle, **learner.counts()})
    finally:
        robot.close()
    return rows


def last_trajectory(world: World, seed: int, settings: dict) -> list[tuple[float, float]] | None:
    """The true (x, y) of every step of the last trial of ``seed``'s job, driven again with the suite's
    ``settings`` (summary.json's): a job replays exactly. None for a baseline."""
    if settings.get("controller", "teseo") not in LEARNERS:
        return None
    overrides = settings.get("overrides", {})
    trials = settings["trials"]
    points = [(world.start.x, world.start.y)]

    def on_step(trial: int, _decision, step) -> None:
        if trial == trials:
            points.append((step.truth.pose.x, step.truth.pose.y))

    run_learner_seed(world, seed, trials, settings.get("max_steps"), settings.get("noise_scale", 1.0),
                     learner_config(settings.get("controller", "teseo"), overrides.get("learner", {})),
                     SimConfig().with_overrides(overrides.get("sim", {})), on_step=on_step)
    return points


def failure_cause(row: dict, world: World) -> str:
    """Why a trial failed, "" if it did not: the row's ``failure`` (``false_arrival``, ``step_limit``,
    ``aborted``), with a step-limit trial whose believed goal (``believed_goal_world``) the body cannot
    reach from where it truly ended called a ``phantom_goal``: drift put the goal the robot chased inside
    an obstacle or beyond a wall."""
    failure = row.get("failure", "" if row["reached"] else "step_limit")
    phantom, final = row.get("believed_goal_world"), row.get("final_xy")
    if failure == "step_limit" and phantom is not None and final is not None \
            and not reachable(world, tuple(final), tuple(phantom)):
        return "phantom_goal"
    return failure


def run_job(job: Job) -> list[dict]:
    """One job's rows, in trial order (deterministic: the same job gives the same rows in any process);
    each with its ``cause`` (:func:`failure_cause`)."""
    rows = _job_rows(job)
    for row in rows:
        row["cause"] = failure_cause(row, job.world)
    return rows


def _job_rows(job: Job) -> list[dict]:
    if job.controller in LEARNERS:
        config = learner_config(job.controller, dict(job.learner))
        sim = SimConfig().with_overrides(dict(job.sim))
        rows = run_learner_seed(job.world, job.seed, job.trials, job.max_steps, job.noise_scale, config, sim)
        return [{**row, "controller": job.controller} for row in rows]
    from services.local_robot import run_controller

    rows = run_controller(job.controller, job.world, job.trials, job.seed, job.max_steps,
                          noise_scale=job.noise_scale)
    for row in rows:
        row.pop("wall_s", None)  # the only key that differs between two runs of the same job
        # a baseline never asks TESEO's reflexes, except the reflexes controller, which is nothing else
        row["reflex_steps"] = row["steps"] if job.controller == "reflexes" else 0
        row["ratio"] = row["path_length_m"] / row["oracle_length_m"]
    return rows


def _run_indexed(item: tuple[int, Job]) -> tuple[int, list[dict]]:
    index, job = item
    return index, run_job(job)


def execute(jobs: Sequence[Job], on_done: Callable[[Job, list[dict]], None], *, workers: int = 1,
            dask: Any = None) -> None:
    """Run ``jobs`` -- in this process (``workers`` 1), a multiprocessing Pool of ``workers``, or on a Dask
    scheduler (``dask``: its address, or a ``dask.distributed.Client`` from :func:`connect_dask`) -- calling
    ``on_done(job, rows)`` in this process as each finishes (in any order). A job's exception propagates
    after the jobs that finished before it were handed over."""
    if dask is not None:
        _execute_dask(jobs, on_done, dask)
    elif workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            on_done(job, run_job(job))
    else:
        from multiprocessing import Pool

        with Pool(min(workers, len(jobs)), initializer=_worker_init) as pool:
            for index, rows in pool.imap_unordered(_run_indexed, list(enumerate(jobs))):
                on_done(jobs[index], rows)
            pool.close()
            pool.join()


def _worker_init() -> None:
    """A Pool worker leaves Ctrl-C to the parent and dies quietly on the SIGTERM of ``Pool.terminate`` (the
    parent's handlers, inherited through fork, would raise KeyboardInterrupt in it)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def check_dask() -> None:
    """A SuiteError unless dask.distributed can be imported (an optional dependency: the 'dask' extra)."""
    try:
        import dask.distributed  # noqa: F401
    except ImportError:
        raise SuiteError("--dask needs dask.distributed: pip install 'teseo[dask]'") from None


def connect_dask(address: str) -> Any:
    """A ``dask.distributed.Client`` of the scheduler at ``address``; a SuiteError if it cannot be reached (Dask's
    connect timeout, 30 s by default)."""
    check_dask()
    from dask.distributed import Client

    try:
        return Client(address)
    except (OSError, TimeoutError, ValueError) as exc:
        raise SuiteError(f"cannot reach the Dask scheduler at {address}: {exc}") from None


def _execute_dask(jobs: Sequence[Job], on_done: Callable[[Job, list[dict]], None], dask: Any) -> None:
    from dask.distributed import as_completed

    client = connect_dask(dask) if isinstance(dask, str) else dask
    futures = client.map(run_job, list(jobs), pure=False)
    index = {future.key: i for i, future in enumerate(futures)}
    try:
        for future in as_completed(futures):
            on_done(jobs[index[future.key]], future.result())
    finally:
        client.cancel(futures)  # on an error or Ctrl-C, leave no job running on the cluster
        if isinstance(dask, str):
            client.close()


# -- the output folder -----------------------------------------------------------------------------------
def world_digest(world: World) -> str:
    """A short hash of the world's content (a resumed folder must have run the same world under that name)."""
    return hashlib.sha256(world.model_dump_json().encode()).hexdigest()[:16]


def git_commit() -> str | None:
    """The checkout's commit (with ``+dirty`` when tracked files differ from it), or None outside git."""
    here = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True,
                                timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "diff", "--quiet", "HEAD", "--"], cwd=here, timeout=10,
                               check=False).returncode != 0
    except (OSError, subprocess.SubprocessError):
        return None
    return commit + ("+dirty" if dirty else "")


def _sort_key(order: dict[str, int]) -> Callable[[dict], tuple]:
    return lambda row: (order.get(row["world"], len(order)), row["world"], row["seed"], row["trial"])


class SuiteDir:
    """``DIR/suite.jsonl`` (a JSON object per trial, appended and flushed per job) and ``DIR/summary.json``."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.rows_path = self.path / ROWS_FILE
        self.summary_path = self.path / SUMMARY_FILE
        self._digests: dict[str, str] = {}  # a resumed folder's world digests (done())

    def check(self, *, force: bool = False, resume: bool = False) -> None:
        """Refuse a non-empty folder unless ``force`` (our two files are then replaced) or ``resume``; a
        SuiteError. Creates nothing."""
        if self.path.exists() and not self.path.is_dir():
            raise SuiteError(f"--out {self.path} is a file, not a folder")
        if resume or force or not self.path.exists() or not any(self.path.iterdir()):
            return
        raise SuiteError(f"--out {self.path} is not empty: --resume to skip the jobs it holds, --force to "
                         "overwrite its suite.jsonl and summary.json")

    def done(self, plan: Plan) -> dict[tuple[str, int], list[dict]]:
        """For ``--resume``: the rows of the jobs this folder holds in full, if it was made with ``plan``'s
        settings and worlds (a SuiteError otherwise); a torn last line (a crash while writing) is dropped."""
        if not self.summary_path.exists():
            return {} if not self.rows_path.exists() else self._refuse("has suite.jsonl but no summary.json")
        before = json.loads(self.summary_path.read_text())
        if before.get("settings") != json.loads(json.dumps(plan.settings())):
            self._refuse(f"was made with other settings ({before.get('settings')} vs {plan.settings()})")
        digests = self._digests = before.get("digests", {})
        for _, world in plan.worlds:
            if digests.get(world.name, world_digest(world)) != world_digest(world):
                self._refuse(f"ran another world named {world.name!r}")
        jobs: dict[tuple[str, int], list[dict]] = {}
        if self.rows_path.exists():
            for line in self.rows_path.read_text().splitlines():
                try:
                    row = json.loads(line)
                except json.JSONDecodeError:
                    continue
                jobs.setdefault((row["world"], row["seed"]), []).append(row)
        return {key: rows for key, rows in jobs.items() if {r["trial"] for r in rows} == set(range(1, plan.trials + 1))}

    def _refuse(self, why: str):
        raise SuiteError(f"cannot resume {self.path}: it {why}; use --force to start over")

    def start(self, plan: Plan, arguments: dict, kept: Iterable[list[dict]] = ()) -> None:
        """Create the folder; write ``kept`` rows (a resume's) as the whole suite.jsonl, and a first summary.json."""
        self.path.mkdir(parents=True, exist_ok=True)
        self._write_rows(sorted((r for rows in kept for r in rows), key=_sort_key(plan.order())))
        self.write_summary(plan, arguments, self.rows(), complete=False)

    def add(self, rows: list[dict]) -> None:
        """One job's rows, on disk before this returns."""
        with open(self.rows_path, "a") as f:
            f.write("".join(json.dumps(row) + "\n" for row in rows))
            f.flush()
            os.fsync(f.fileno())

    def finish(self, plan: Plan, arguments: dict, wall_s: float | None = None) -> dict[str, dict]:
        """Rewrite suite.jsonl in (world, seed, trial) order and summary.json with the table's numbers."""
        rows = sorted(self.rows(), key=_sort_key(plan.order()))
        self._write_rows(rows)
        return self.write_summary(plan, arguments, rows, complete=True, wall_s=wall_s)

    def rows(self) -> list[dict]:
        return [json.loads(line) for line in self.rows_path.read_text().splitlines() if line.strip()]

    def _write_rows(self, rows: list[dict]) -> None:
        tmp = self.rows_path.with_suffix(".jsonl.tmp")
        tmp.write_text("".join(json.dumps(row) + "\n" for row in rows))
        os.replace(tmp, self.rows_path)  # atomic: a crash leaves the old file or the new one

    def write_summary(self, plan: Plan, arguments: dict, rows: list[dict], *, complete: bool,
                      wall_s: float | None = None) -> dict[str, dict]:
        per_world = summaries(rows, [w.name for _, w in plan.worlds])
        summary = {
            "complete": complete,
            "arguments": arguments,
            "settings": plan.settings(),
            "overrides": {"learner": plan.learner, "sim": plan.sim},
            "git_commit": git_commit(),
            "worlds": {w.name: {"source": source, "max_steps": plan.steps_for(w), **per_world.get(w.name, {})}
                       for source, w in plan.worlds},
            # a resume's earlier worlds keep theirs, so a later resume still checks them
            "digests": {**self._digests, **{w.name: world_digest(w) for _, w in plan.worlds}},
            "jobs": len(plan.jobs()),
            "rows": len(rows),
            "wall_s": wall_s,
        }
        tmp = self.summary_path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(summary, indent=1) + "\n")
        os.replace(tmp, self.summary_path)
        return per_world
