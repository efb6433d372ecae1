"""What the critic says about a route: b_j - b0_j along a trial's path.

For each chosen trial, the modules that chose its first steps in order, each shown as the gap between
its learned b_j (after the trial's backward update, VI.D) and the map-free estimate b0_j it was created
with (V.A), followed by the first letter of the rule that chose the step (``Decision.reason``: o own,
b borrowed, s stay, u unexperienced, g grown_from_neighbour, r remembered_bump, n near_echo, l
loop_escape); ``R`` is a step no module chose. Along a good route the gaps stay near 0; a route that
detours (into the alcove, say) leaves every module before the detour well below its estimate.

    .venv/bin/python bench/route_values.py --seeds 2,3,4,9 --trials 10 [--show 2,6,10] [--steps 20]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np

from services.learner.core import Learner
from services.local_robot import LocalRobot, run_learning_trial
from services.simulator.world import load_world
from teseo.experiment import seed_runs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=seed_runs.seeds_arg, default=[2, 3, 4, 9])
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--show", type=seed_runs.seeds_arg, default=[2, 6, 10], help="trials to print")
    parser.add_argument("--steps", type=int, default=20, help="steps of each trial to print")
    parser.add_argument("--max-steps", type=int, default=400)
    args = parser.parse_args()
    world = load_world("office_corridor")
    print("seed trial steps  b_j - b0_j of the module that chose each step, and the rule")
    for seed in args.seeds:
        robot = LocalRobot(world, seed=seed)
        learner = Learner(rng=np.random.default_rng(seed))
        try:
            for trial in range(1, args.trials + 1):
                chosen: list[tuple[int | None, str]] = []
                row = run_learning_trial(robot, learner, trial, args.max_steps, seed,
                                         on_step=lambda d, _s, c=chosen: c.append((d.module, d.reason)))
                if trial in args.show:
                    net = learner.net
                    cells = ["R" if m is None else f"{net.b[m] - net.b0[m]:+.0f}{(reason or '?')[0]}"
                             for m, reason in chosen[: args.steps]]
                    print(f"{seed:>4} {trial:>5} {row['steps']:>5}  " + " ".join(cells))
        finally:
            robot.close()


if __name__ == "__main__":
    main()
