"""The obstacle scenario over many seeds: does the learned robot get round a new obstacle and back?

``teseo run --scenario obstacle`` shows one seed. This runs the same three phases on
:class:`services.local_robot.LocalRobot` for each seed -- 15 learning trials on ``office_corridor``, 3 with the
box of ``office_corridor_obstacle`` on the route, 3 without it again -- with one learner carried
through, and prints each seed's last six trials (path / that world's oracle; ``!`` a step-limit
trial, ``*`` a collision) and a summary.

    .venv/bin/python bench/scenario_seeds.py [--seeds 0-9] [--set KEY=VALUE ...]

``--set`` overrides a learner default as in ``bench/sweep_learner.py``.
"""

from __future__ import annotations

import argparse
import sys
from multiprocessing import Pool
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np

from services.learner.config import LearnerConfig
from services.learner.core import Learner
from services.local_robot import LocalRobot, run_learning_trial
from services.simulator.oracle import oracle_length_m
from services.simulator.world import load_world
from teseo.experiment.plan import OBSTACLE_WORLD
from teseo.experiment.seed_runs import add_set_argument, seeds_arg

PHASES = (("office_corridor", 15), (OBSTACLE_WORLD, 3), ("office_corridor", 3))


def run_seed(job: tuple[int, int, dict]) -> list[dict]:
    """One seed's scenario; a row per trial of the last two phases."""
    seed, max_steps, overrides = job
    learner = Learner(LearnerConfig().with_overrides(overrides), np.random.default_rng(seed))
    robots = {name: LocalRobot(name, seed=seed) for name, _ in PHASES}
    oracles = {name: oracle_length_m(load_world(name)) for name, _ in PHASES}
    rows, trial = [], 0
    try:
        for phase, (name, count) in enumerate(PHASES):
            for _ in range(count):
                trial += 1
                row = run_learning_trial(robots[name], learner, trial, max_steps, seed)
                if phase:
                    rows.append({"phase": phase, "ratio": row["path_length_m"] / oracles[name], **row})
    finally:
        for robot in robots.values():
            robot.close()
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=seeds_arg, default=seeds_arg("0-9"))
    parser.add_argument("--max-steps", type=int, default=400)
    add_set_argument(parser)
    args = parser.parse_args()
    overrides = dict(args.set)
    with Pool(2) as pool:
        results = pool.map(run_seed, [(s, args.max_steps, overrides) for s in args.seeds])
    print(f"obstacle scenario, seeds {args.seeds[0]}..{args.seeds[-1]}, overrides {overrides or 'none'}")
    print("seed  with the box (3)      without it again (3)")
    for seed, rows in zip(args.seeds, results, strict=False):
        cells = [f"{r['ratio']:5.2f}{'!' if not r['reached'] else '*' if r['collisions'] else ' '}" for r in rows]
        print(f"{seed:4d}  {' '.join(cells[:3])}   {' '.join(cells[3:])}")
    box = [r for rows in results for r in rows if r["phase"] == 1]
    back = [r for rows in results for r in rows if r["phase"] == 2]
    print(f"with the box: {sum(r['reached'] for r in box)}/{len(box)} reached, median "
          f"{np.median([r['ratio'] for r in box]):.2f}x; without it again: {sum(r['reached'] for r in back)}/"
          f"{len(back)} reached, median {np.median([r['ratio'] for r in back]):.2f}x, "
          f"{sum(r['ratio'] <= 1.15 for r in back)} within 1.15x")


if __name__ == "__main__":
    main()
