"""``teseo suite``: the learner (or a baseline) over every world × seed, in parallel, without Zenoh.

    teseo suite --world W [--world W2 ...] --seeds A-B --trials N --out DIR [--workers K] [--max-steps M]
                [--set KEY=VALUE ...] [--controller teseo|reflexes|apf|vfh] [--noise-scale X]
                [--dask ADDRESS] [--force | --resume]

The logic lives in :mod:`teseo.experiment.suite_runner`; this module declares the flags and reports (docs/running.md).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the library is imported inside the command: --help needs none of it
    from teseo.experiment.suite_runner import Plan, SuiteDir


def add_parser(sub) -> None:
    p = sub.add_parser(
        "suite", help="run the learner (or a baseline) over worlds × seeds without Zenoh; a table and JSONL rows",
        description="One job per world × seed: all its trials in order with one learner, on the same cores and "
                    "seeds as `teseo run --seed S` (services.local_robot.LocalRobot). Writes DIR/suite.jsonl (a row per "
                    "trial, flushed per job) and DIR/summary.json, and prints a table per world.")
    p.add_argument("--world", action="append", required=True, metavar="W",
                   help="a bundled world name, a world JSON file, or a folder of them (repeatable)")
    p.add_argument("--seeds", required=True, metavar="A-B", help="seeds: A-B, A, or A,B,C (ranges allowed)")
    p.add_argument("--trials", type=int, required=True, metavar="N", help="trials per seed")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (must be empty or new)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, metavar="K",
                   help="parallel worker processes; 1 runs in this process (default: CPUs, %(default)s)")
    p.add_argument("--max-steps", type=int, default=None, metavar="M",
                   help="step limit of a trial (default: 10x the world's oracle in steps, at least 400)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="settings",
                   help="a learner setting (KEY or learner.KEY; reflex.KEY for the reflexes) or a simulator "
                        "one (sim.KEY), values as JSON; repeatable; --controller teseo or paper only")
    p.add_argument("--controller", default="teseo", metavar="C",
                   help="teseo (the learner, default), paper (the paper's learner: LearnerConfig.paper(), every "
                        "mechanism of ours off), or a baseline: reflexes, apf, vfh")
    p.add_argument("--noise-scale", type=float, default=1.0, metavar="X",
                   help="multiplies every sensor and odometry noise level (default 1)")
    p.add_argument("--dask", default=None, metavar="ADDRESS",
                   help="send the jobs to this Dask distributed scheduler (e.g. tcp://host:8786) instead of "
                        "local processes; needs the 'dask' extra")
    again = p.add_mutually_exclusive_group()
    again.add_argument("--force", action="store_true", help="overwrite DIR's suite.jsonl and summary.json")
    again.add_argument("--resume", action="store_true",
                       help="keep the jobs DIR/suite.jsonl holds in full and run the others (same settings)")
    p.set_defaults(func=cmd_suite)


def _error(message: str) -> int:
    print(f"teseo suite: error: {message}", file=sys.stderr)
    return 2


def cmd_suite(args: argparse.Namespace) -> int:
    from teseo.experiment import suite_runner

    try:
        plan = suite_runner.plan(args.world, args.seeds, args.trials, max_steps=args.max_steps,
                          controller=args.controller, noise_scale=args.noise_scale, settings=args.settings)
        if args.workers < 1:
            raise suite_runner.SuiteError(f"--workers {args.workers}: at least 1")
        out = suite_runner.SuiteDir(args.out)
        out.check(force=args.force, resume=args.resume)
        kept = out.done(plan) if args.resume else {}
        client = suite_runner.connect_dask(args.dask) if args.dask is not None else None  # reachable, before DIR
    except suite_runner.SuiteError as exc:
        return _error(str(exc))
    try:
        return _run(args, plan, out, kept, client)
    finally:
        if client is not None:
            client.close()


def _run(args: argparse.Namespace, plan: Plan, out: SuiteDir, kept: dict, client: Any) -> int:
    """The checked suite: run what is missing, write, report."""
    from teseo.analysis import suite_tables
    from teseo.experiment import suite_runner

    arguments = {"world": args.world, "seeds": args.seeds, "trials": args.trials, "out": args.out,
                 "workers": args.workers, "max_steps": args.max_steps, "set": args.settings,
                 "controller": args.controller, "noise_scale": args.noise_scale, "dask": args.dask,
                 "force": args.force, "resume": args.resume}
    every = plan.jobs()
    jobs = [job for job in every if job.key not in kept]
    out.start(plan, arguments, kept.values())  # rows of jobs outside this plan are kept too, never dropped
    progress = _Progress(len(every), len(every) - len(jobs))
    if kept:
        progress.note(f"resuming {args.out}: {len(every) - len(jobs)} jobs kept, {len(jobs)} to run")

    def done(job, rows: list[dict]) -> None:
        out.add(rows)
        progress.job(job, rows)

    start = time.perf_counter()
    try:
        suite_runner.execute(jobs, done, workers=args.workers, dask=client)
    except KeyboardInterrupt:
        progress.close()
        print(f"teseo suite: interrupted; the finished jobs' rows are in {out.rows_path} (--resume continues)",
              file=sys.stderr)
        raise
    except Exception as exc:  # noqa: BLE001 -- a job's error, of any kind: what finished is on disk
        progress.close()
        print(f"teseo suite: a job failed ({type(exc).__name__}: {exc}); the finished jobs' rows are in "
              f"{out.rows_path} (--resume continues)", file=sys.stderr)
        return 1
    progress.close()
    per_world = out.finish(plan, arguments, wall_s=time.perf_counter() - start)
    controller = {"teseo": "TESEO", "paper": "TESEO, the paper's learner"}.get(plan.controller, plan.controller)
    print(f"{controller}: {len(plan.seeds)} seeds x {plan.trials} trials per world "
          f"(ratios: path / oracle; good seeds: each of the last {suite_tables.LAST} trials reached, "
          f"<= {suite_tables.GOOD_RATIO}x, no collision)")
    print(suite_tables.table(per_world))
    worse = suite_tables.worse_than_first(per_world)
    jobs = sum(len(s["worse_seeds"]) for s in per_world.values())
    print(f"worse than trial 1 over the last {suite_tables.LAST} trials: {jobs} of "
          f"{sum(s['seeds'] for s in per_world.values())} jobs, in {len(worse)} worlds" + "".join(f"\n  {w}" for w in worse))
    visible = [s["visible_collisions"] for s in per_world.values()]
    if None not in visible:
        print(f"collisions with an obstacle a ranger sees: {sum(visible)} of "
              f"{sum(s['collisions'] for s in per_world.values())} (the rest: what no ranger can see)")
    print(f"rows: {out.rows_path}; summary: {out.summary_path}")
    return 0


class _Progress:
    """A tqdm bar over all jobs when stdout is a terminal, else a plain line per finished job."""

    def __init__(self, total: int, initial: int = 0):
        self.total, self.count = total, initial
        self.bar = None
        if sys.stdout.isatty():
            from tqdm import tqdm

            tqdm.monitor_interval = 0  # no monitor thread: the Pool forks this process after the bar exists
            self.bar = tqdm(total=total, initial=initial, unit="job", file=sys.stdout, dynamic_ncols=True)

    def note(self, text: str) -> None:
        if self.bar is not None:
            self.bar.write(text)
        else:
            print(text, flush=True)

    def job(self, job, rows: list[dict]) -> None:
        self.count += 1
        reached = sum(bool(r["reached"]) for r in rows)
        last = rows[-1]["path_length_m"] / rows[-1]["oracle_length_m"]
        what = f"{job.world.name} seed {job.seed}: {reached}/{len(rows)} reached, last trial {last:.2f}x"
        if self.bar is not None:
            self.bar.set_postfix_str(what, refresh=False)
            self.bar.update(1)
        else:
            print(f"[{self.count}/{self.total}] {what}", flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
