"""The speed of ``teseo suite``: trials per second with ``--workers 1`` and ``--workers 2``, in one run.

Runs the same jobs (one world × one seed each, every trial of a seed in order with one learner) through
:func:`teseo.suite_runner.execute` in this process, then on a Pool of 2 (its start-up included), checks that the
rows are identical, and prints both speeds, their ratio, the CPU time per trial (the Pool's cost shows
there, whatever else the machine runs) and the machine's load average (other work on the machine takes
cores from the Pool).

    .venv/bin/python bench/bench_suite.py [--world office_corridor] [--seeds 0-9] [--trials 3] [--max-steps M]
"""

from __future__ import annotations

import argparse
import os
import resource
import time

from teseo.experiment import suite_runner


def _cpu_s() -> float:
    """CPU seconds (user + system) of this process and of its children that have ended."""
    return sum(r.ru_utime + r.ru_stime for r in (resource.getrusage(resource.RUSAGE_SELF),
                                                resource.getrusage(resource.RUSAGE_CHILDREN)))


def timed(jobs: list[suite_runner.Job], workers: int) -> tuple[float, float, list[dict]]:
    """Wall and CPU seconds to run ``jobs`` on ``workers`` (the Pool's workers have ended when it returns),
    and their rows in (world, seed, trial) order."""
    rows: list[dict] = []
    start, cpu = time.perf_counter(), _cpu_s()
    suite_runner.execute(jobs, lambda job, job_rows: rows.extend(job_rows), workers=workers)
    wall, cpu = time.perf_counter() - start, _cpu_s() - cpu
    return wall, cpu, sorted(rows, key=lambda r: (r["world"], r["seed"], r["trial"]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", action="append", default=None)
    parser.add_argument("--seeds", default="0-9")
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--max-steps", type=int, default=None, help="default: teseo suite's")
    args = parser.parse_args()
    plan = suite_runner.plan(args.world or ["office_corridor"], args.seeds, args.trials, max_steps=args.max_steps)
    jobs = plan.jobs()
    trials = len(jobs) * plan.trials
    speeds = {}
    reference = None
    for workers in (1, 2):
        wall, cpu, rows = timed(jobs, workers)
        reference = reference or rows
        assert rows == reference, "rows differ between --workers 1 and 2"
        speeds[workers] = trials / wall
        steps = sum(r["steps"] for r in rows)
        print(f"--workers {workers}: {trials} trials ({steps} steps) in {wall:.1f} s = {speeds[workers]:.2f} trials/s; "
              f"{cpu / trials:.3f} CPU s per trial")
    print(f"ratio workers 2 / workers 1: {speeds[2] / speeds[1]:.2f}x (rows identical)")
    # other work on the machine takes cores from the Pool: the ratio means something only on an idle one
    print(f"load average at the end (1, 5, 15 min): {', '.join(f'{x:.2f}' for x in os.getloadavg())} "
          f"on {os.cpu_count()} CPUs")


if __name__ == "__main__":
    main()
