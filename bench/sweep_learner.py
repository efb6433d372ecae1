"""The learner's sensitivity to the constants the paper leaves open: k_z, k_d, sigma, the receptive fields, the metric.

For each constant, a few values (everything else at the defaults of ``LearnerConfig``) run TESEO on
:class:`services.local_robot.LocalRobot` for a few seeds -- the same cores and per-trial seeds as
``teseo run`` and ``bench/seed_runs.py`` -- and the learning-curve summary is printed:
the median path/oracle ratio of trial 1, of the second half of the trials pooled and of the last
trial; the share of second-half trials within 1.15x the oracle; the seeds whose last trial is
<= 1.15x with no collision in the last three; step-limit trials; collisions.

    .venv/bin/python bench/sweep_learner.py [--seeds 0-9] [--trials 10] [--only k_z,metric_scale]
    .venv/bin/python bench/sweep_learner.py --set k_z=-1.5 --set reflex.margin_m=0.2   # one config

``--set KEY=VALUE`` overrides a default for every run (``reflex.<key>`` for the reflexes); with no
sweep selected (``--only none``) only that configuration runs, with every trial per seed printed.
docs/learner.md quotes the table this prints.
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
from services.simulator.oracle import oracle_length_m
from services.simulator.world import load_world
from teseo.experiment import seed_runs

#: the sweep: constant -> values tried (the default is always among them)
SWEEP: dict[str, list] = {
    "k_z": [-0.1, -0.3, -0.5, -1.0, -2.0],
    "k_d": [0.2, 0.35, 0.5],
    "sigma_per_count": [0.1, 0.3, 0.5],
    "sigma_floor": [0.0, 0.1, 0.2],
    "delta_tolerance": [0.0, 0.15, 0.3, 0.5],
    "c_counts": ["penalty", "not_improved"],
    "metric_scale": [0.5, 0.65, 0.8, 0.9],
    "ir_weight": [1.0, 2.0, 4.0, 5.0],
    "neighbour_scale": [1.0, 1.5, 2.0, 2.5],
    "borrow_margin": [0.0, 2.0, 3.0, 4.0, 5.0],
    "grow_from_neighbours": [False, True],
    "neighbours_beyond_fields": [False, True],
    "d_max": [0.6, 0.7, 1.0],
    "goal_weight": [1.0, 2.0, 3.0],
    "field_shape": ["biweight", "linear"],
    "backward_eta": [None, 0.5, 1.0],
    "inherit_b": [False, True],
    "explore_per_visit": [False, True],
    "collision_is_bad": [False, True],
    "reflex.remember_bumps": [False, True],
    "loop_radius_m": [0.15, 0.25, 0.4],
}


def run_seed(job: tuple) -> list[dict]:
    """One seed's trials, exactly as bench/seed_runs.py runs them, with a configuration's overrides:
    ``(overrides, world, seed, trials, max_steps, noise_scale, SimConfig)``."""
    overrides, world_name, seed, trials, max_steps, noise, sim = job
    return seed_runs.run_seed((world_name, seed, trials, max_steps, noise,
                                      LearnerConfig().with_overrides(overrides), sim))


def seed_good(rows: list[dict]) -> bool:
    """The last trial within 1.15x the oracle, no collision in the last three."""
    return rows[-1]["ratio"] <= 1.15 and sum(r["collisions"] for r in rows[-3:]) == 0


def summary(results: list[list[dict]]) -> dict:
    """Medians over seeds, and over the second half of the trials pooled (one trial's median is noisy)."""
    last = len(results[0])
    ratios = np.array([[r["ratio"] for r in rows] for rows in results])
    late = ratios[:, last // 2:]
    good = sum(seed_good(rows) for rows in results)
    return {"t1": float(np.median(ratios[:, 0])), "late": float(np.median(late)), "last": float(np.median(ratios[:, -1])),
            "late_good": float(np.mean(late <= 1.15)), "good": good, "seeds": len(results),
            "limit": sum(not r["reached"] for rows in results for r in rows),
            "collisions": sum(r["collisions"] for rows in results for r in rows),
            "late_collisions": sum(r["collisions"] for rows in results for r in rows[last // 2:])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    seed_runs.add_run_arguments(parser)
    parser.add_argument("--only", default=",".join(SWEEP), help="constants to sweep (comma list, or 'none')")
    seed_runs.add_set_argument(parser)
    args = parser.parse_args()
    base = dict(args.set)
    names = [] if args.only == "none" else [n for n in args.only.split(",") if n]
    configs = [("defaults" if not base else "set", None, dict(base))]
    for name in names:
        for value in SWEEP[name]:
            configs.append((name, value, {**base, name: value}))
    sim = seed_runs.sim_config(args)
    jobs = [(cfg, args.world, s, args.trials, args.max_steps, args.noise_scale, sim) for _, _, cfg in configs
            for s in args.seeds]
    oracle = oracle_length_m(load_world(args.world))
    print(f"world {args.world}, oracle {oracle:.2f} m, seeds {args.seeds[0]}..{args.seeds[-1]}, "
          f"{args.trials} trials, noise x{args.noise_scale}{seed_runs.sim_label(args)}, "
          f"overrides {base or 'none'}")
    half = args.trials // 2 + 1
    print(f"{'constant':17s} {'value':>8s}  t1     t{half}-{args.trials}  t{args.trials}   <=1.15  good  limit  collisions")
    with Pool(args.workers, maxtasksperchild=4) as pool:
        it = pool.imap(run_seed, jobs)
        for name, value, _cfg in configs:
            results = [next(it) for _ in args.seeds]
            s = summary(results)
            shown = "" if value is None and name in ("defaults", "set") else value
            print(f"{name:17s} {shown!s:>8s}  {s['t1']:4.2f}  {s['late']:5.2f}   {s['last']:4.2f}  {s['late_good']:5.0%}  "
                  f"{s['good']:2d}/{s['seeds']}  {s['limit']:4d}  {s['collisions']:3d} ({s['late_collisions']} late)",
                  flush=True)
            if not names:
                lines = []
                for seed, rows in zip(args.seeds, results, strict=False):
                    cells = " ".join(f"{r['ratio']:5.2f}{'' if r['reached'] else '!'}" for r in rows)
                    lines.append(f"{cells}  coll {' '.join(str(r['collisions']) for r in rows)}")
                    print(f"  seed {seed:>2}  {lines[-1]}")
                never = sum(seed_runs.never_found(rows, seed_good(rows)) for rows in results)
                print(f"  of the {s['seeds'] - s['good']} seeds not good, {never} never had a trial within 1.15x "
                      f"(a route never found) and {s['seeds'] - s['good'] - never} had one (found, then lost or "
                      f"a late collision); {len(set(lines))} distinct runs (different rows above)")
    print(f"(medians over seeds {args.seeds[0]}..{args.seeds[-1]}; t{half}-{args.trials}: the second half of the trials "
          f"pooled; <=1.15: its share of trials within 1.15x the oracle; good: seeds whose last trial is <= 1.15x "
          f"with no collision in the last three; limit: trials that hit the step limit; collisions: all trials "
          f"and the second half)")

if __name__ == "__main__":
    main()
