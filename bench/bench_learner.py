"""Decide-and-learn for one step in the learner's pure core, at several network sizes.

Builds a network of N exemplars (spread over modules of 10) from random situations, then times
``Learner.observe`` (classify, learn from the last step, choose the next action) on situations
near the stored ones, so that a module classifies them (the network path, not the reflexes).

    .venv/bin/python bench/bench_learner.py [--sizes 100 1000 2000 10000] [--steps 2000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from services.learner.config import LearnerConfig
from services.learner.core import Feedback, Learner, Observation

#: the defaults, but for the network's guard: random situations put echoes all round, and the guard would
#: hand most steps to the reflexes (and grow the network), which is not the path timed here. The guard's
#: own test is one more corridor_free call a step.
CONFIG = LearnerConfig().with_overrides({"reflex.network_guard_m": 0.0})


def build(n: int, rng: np.random.Generator) -> tuple[Learner, np.ndarray]:
    learner = Learner(CONFIG, np.random.default_rng(0))
    net = learner.net
    centres = rng.uniform(0, 1, (n, 40))
    for k, v in enumerate(centres):
        if k % 10 == 0:
            j = net.new_module(int(rng.integers(16)), float(-rng.uniform(1, 10)))
        net.add_exemplar(v, j)
    return learner, centres


def time_steps(learner: Learner, centres: np.ndarray, steps: int, rng: np.random.Generator) -> float:
    learner.start_trial()
    picks = rng.integers(len(centres), size=steps + 1)
    noise = rng.normal(0, 0.01, (steps + 1, 40))
    # the odometry moves on a step a time, so the learner's loop breaker never hands over to the reflexes
    obs = [Observation(np.clip(centres[p] + e, 0, 1), 5.0, 0.0, odom=(0.254 * k, 0.0, 0.0))
           for k, (p, e) in enumerate(zip(picks, noise, strict=False))]
    learner.observe(obs[0])
    start = time.perf_counter()
    for o in obs[1:]:
        learner.observe(o, Feedback(-0.2))
    return (time.perf_counter() - start) / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[100, 1000, 2000, 10000])
    parser.add_argument("--steps", type=int, default=2000)
    args = parser.parse_args()
    rng = np.random.default_rng(1)
    base = None
    print(f"{'exemplars':>10} {'us/step':>10} {'x vs first':>11}")
    for n in args.sizes:
        learner, centres = build(n, rng)
        per = time_steps(learner, centres, args.steps, rng) * 1e6
        base = base or per
        print(f"{n:>10} {per:>10.1f} {per / base:>11.2f}")


if __name__ == "__main__":
    main()
