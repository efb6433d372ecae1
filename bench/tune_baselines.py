"""Tune the APF and VFH+ baselines once, on the world ``tuning_room`` only, by a small grid search.

    .venv/bin/python bench/tune_baselines.py                 # both, prints every candidate and the winners
    .venv/bin/python bench/tune_baselines.py --controller vfh

Each candidate config runs one trial from each of the tuning starts (the world's own start and three more
poses in the same room, so that the partition, the boxes and the pillar are each met head-on) for each of
the seeds, on :class:`services.local_robot.LocalRobot` with the default sensor noise. The score of a candidate is
the task's own objective, the one TESEO learns: the mean over those runs of the evaluator's total cost
of the trial, ``-sum(z)`` (every step costs, long steps, narrow clearance and emergency stops cost more,
a collision costs 3), divided by the number of oracle steps of its start (so that every start weighs
alike; a straight free path scores about 0.2). A run that does not reach the goal within ``MAX_STEPS``
keeps the cost of all its steps plus ``FAIL_COST``. Lower is better; ties go to the first in grid order.
The winners were frozen as the defaults of ``ApfConfig`` and ``VfhConfig``. The office worlds
(``office_corridor*``) are never used here: they are the test set.

TESEO's reflexes are not tuned (they are the learner's own ReflexConfig); their score is printed for
reference.
"""

from __future__ import annotations

import argparse
import itertools
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, replace

import numpy as np

from services.controllers.apf import ApfConfig, ApfController
from services.controllers.reflex_baseline import ReflexController
from services.controllers.vfh import VfhConfig, VfhController
from services.local_robot import run_controller
from services.robot import NOMAD
from services.simulator.oracle import oracle_length_m
from services.simulator.world import Start, World, load_world

WORLD = "tuning_room"
#: The world's start plus three poses in the same room: across the box, down past a box, over the partition.
TUNING_STARTS: tuple[tuple[float, float, float] | None, ...] = (None, (3.3, 0.6, 0.0), (6.2, 4.3, -90.0),
                                                                (1.0, 4.2, 0.0))
SEEDS = (0, 1, 2)
MAX_STEPS = 150  # ~5x the longest tuning oracle path (7.3 m = 29 steps)
FAIL_COST = 3.0  # per oracle step, on top of the cost of the MAX_STEPS steps it wasted

APF_GRID = {"eta": [0.002, 0.003, 0.005, 0.0075, 0.01, 0.02, 0.05], "rho_0_m": [0.3, 0.4, 0.5, 0.6, 1.0, 1.5]}
VFH_GRID = {"window_m": [0.75, 1.0, 1.25, 2.0], "thresholds": [(0.2, 0.4), (0.4, 0.6), (0.6, 0.8)],
            "s_max": [2, 4, 8, 16], "beam_half_deg": [0.0, 11.25]}


def worlds() -> list[World]:
    base = load_world(WORLD)
    return [base if s is None else base.model_copy(update={"start": Start(x=s[0], y=s[1], theta_deg=s[2])})
            for s in TUNING_STARTS]


def evaluate(job: tuple[str, object]) -> dict:
    """Score one candidate config over every tuning start and seed."""
    name, config = job
    costs, reached, collisions, stops, ratios = [], 0, 0, 0, []
    for world in worlds():
        oracle = oracle_length_m(world)
        oracle_steps = oracle / NOMAD.step_m
        for seed in SEEDS:
            controller = {"apf": lambda: ApfController(config), "vfh": lambda: VfhController(config),
                          "reflexes": lambda: ReflexController()}[name]()
            row = run_controller(name, world, 1, seed, MAX_STEPS, controller=controller)[0]
            ratio = row["path_length_m"] / oracle
            costs.append(row["cost"] / oracle_steps + (0.0 if row["reached"] else FAIL_COST))
            reached += row["reached"]
            collisions += row["collisions"]
            stops += row["emergency_stops"]
            if row["reached"]:
                ratios.append(ratio)
    return {"name": name, "config": config, "score": float(np.mean(costs)), "runs": len(costs),
            "reached": reached, "collisions": collisions, "stops": stops,
            "ratio": float(np.mean(ratios)) if ratios else float("nan")}


def candidates(name: str) -> list:
    if name == "apf":
        return [replace(ApfConfig(), eta=eta, rho_0_m=rho) for eta, rho in
                itertools.product(APF_GRID["eta"], APF_GRID["rho_0_m"])]
    if name == "vfh":
        return [replace(VfhConfig(), window_m=w, tau_low=lo, tau_high=hi, s_max=s, beam_half_deg=b)
                for w, (lo, hi), s, b in itertools.product(*VFH_GRID.values())]
    return [None]


def _tuned(name: str, config) -> str:
    if config is None:
        return "LearnerConfig().reflex (not tuned)"
    keys = {"apf": ("eta", "rho_0_m"), "vfh": ("window_m", "tau_low", "tau_high", "s_max", "beam_half_deg")}[name]
    d = asdict(config)
    return " ".join(f"{k}={d[k]}" for k in keys)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", choices=["apf", "vfh", "reflexes", "all"], default="all")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (this machine has 2 cores)")
    args = parser.parse_args()
    names = ["apf", "vfh", "reflexes"] if args.controller == "all" else [args.controller]
    print(f"world {WORLD}, starts {[s or 'world start' for s in TUNING_STARTS]}, seeds {SEEDS}, "
          f"max {MAX_STEPS} steps; score = mean(-sum(z) / oracle steps [+ {FAIL_COST} if not reached])")
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for name in names:
            results = list(pool.map(evaluate, [(name, c) for c in candidates(name)]))
            print(f"\n{name}: {len(results)} candidate(s)")
            print(f"  {'score':>6} {'reached':>8} {'path/oracle':>11} {'coll':>5} {'stops':>5}  config")
            for r in sorted(results, key=lambda r: r["score"]):
                print(f"  {r['score']:6.3f} {r['reached']:>4}/{r['runs']:<3} {r['ratio']:11.2f} {r['collisions']:5d} "
                      f"{r['stops']:5d}  {_tuned(name, r['config'])}")
            best = min(results, key=lambda r: r["score"])
            print(f"  winner {name}: {_tuned(name, best['config'])} (score {best['score']:.3f})")
    print(f"\n{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
