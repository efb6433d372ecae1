"""What the trial map costs a step the boundary follower leads, and a step the map guard checks, against the
hand rule's step.

A 10 x 6 m building of four rooms is written into a ``TrialMap`` as infrared echoes (about what a long
trial has seen). Each timed step then changes the map (one ray's echo, as every step does) and asks
:func:`services.learner.trial_map.descend` for the way: a fresh Dijkstra over the grid; or
:func:`services.learner.trial_map.guard` whether a step 90 deg off the way may pass (the guard's own field,
as fresh, and the replacement step). Beside them,
``BoundaryFollower.direction`` on the same free ranges (the hand rule: no map). Printed as a ratio
measured in this run. Then what a user feels: whole control steps (simulator, sensing, learner) of a few
learning trials on a suite world, with the map guard on (the default) and off, per step.

    .venv/bin/python bench/bench_trial_map.py [--steps 200] [--world go_south] [--trials 3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from services.learner.boundary import BoundaryFollower
from services.learner.config import LearnerConfig, ReflexConfig
from services.learner.trial_map import TrialMap, Weighing, descend, guard
from teseo.experiment.suite_runner import run_learner_seed


def building(cell_m: float) -> TrialMap:
    m = TrialMap(cell_m=cell_m)
    walls = [((0, 0), (10, 0)), ((10, 0), (10, 6)), ((10, 6), (0, 6)), ((0, 6), (0, 0)),
             ((5, 0), (5, 2.5)), ((5, 3.6), (5, 6)), ((0, 3), (2, 3)), ((3.1, 3), (10, 3))]
    for (x0, y0), (x1, y1) in walls:
        n = int(np.hypot(x1 - x0, y1 - y0) / (cell_m / 2)) + 1
        for t in np.linspace(0.0, 1.0, n):
            m.ir[m.cell(x0 + t * (x1 - x0), y0 + t * (y1 - y0))] = 1
    return m


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--world", default="go_south")
    parser.add_argument("--trials", type=int, default=3)
    args = parser.parse_args()
    config = ReflexConfig()
    rng = np.random.default_rng(0)
    safe = np.ones(16, dtype=bool)
    xy, bearing, distance = (2.0, 1.5), 60.0, 5.5  # start room, goal in the far room behind two walls

    def timed(ask) -> float:
        m = building(config.map_cell_m)
        start = time.perf_counter()
        for _ in range(args.steps):
            m.see(xy, bearing + np.arange(16) * 22.5, rng.uniform(0.2, 0.7, 16), np.full(16, 9.0))
            ask(m)
        return (time.perf_counter() - start) / args.steps

    map_s = timed(lambda m: descend(m, xy, bearing, distance, safe))
    guard_s = timed(lambda m: guard(m, xy, bearing, distance, 90.0, safe, config.map_guard_m,
                                    Weighing.for_guard(config)))
    follower = BoundaryFollower(config, phase="follow", hand=1, hit_m=6.0, hit_xy=xy)
    free = rng.uniform(0.2, 2.0, (args.steps, 16))
    start = time.perf_counter()
    for f in free:
        follower.direction(f, safe, 0.0, distance, xy, 30.0)
    hand_s = (time.perf_counter() - start) / args.steps
    print(f"map cells: {len(building(config.map_cell_m).obstacles())}, grid cell {config.map_cell_m} m")
    print(f"{'follower step':<28} {'us/step':>10} {'x hand rule':>12}")
    print(f"{'hand rule (boundary.py)':<28} {hand_s * 1e6:>10.0f} {1.0:>12.1f}")
    print(f"{'trial map (see + descend)':<28} {map_s * 1e6:>10.0f} {map_s / hand_s:>12.1f}")
    print(f"{'map guard (see + guard)':<28} {guard_s * 1e6:>10.0f} {guard_s / hand_s:>12.1f}")
    per_step = {}
    for guarded in (False, True):
        learner_config = LearnerConfig().with_overrides({"reflex.map_guard": guarded})
        start = time.perf_counter()
        rows = run_learner_seed(args.world, 0, args.trials, None, config=learner_config)
        per_step[guarded] = (time.perf_counter() - start) / sum(r["steps"] for r in rows)
    print(f"{args.world}, seed 0, {args.trials} trials: a control step with the map guard costs "
          f"{per_step[True] / per_step[False]:.2f}x one without ({per_step[False] * 1e3:.1f} ms without)")


if __name__ == "__main__":
    main()
