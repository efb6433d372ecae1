"""The baselines' table of docs/baselines.md: each controller for K trials per seed on the local robot.

Runs :func:`services.local_robot.run_controller` (no Zenoh: the same cores and per-trial seeds as
``teseo suite --controller C``) and prints, per controller, the share reached, SPL-like figures and
the mean steps::

    .venv/bin/python bench/baseline_table.py --seeds 0-4 --trials 2
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from services.local_robot import DEFAULT_MAX_STEPS, run_controller, summarize


def _seeds(spec: str) -> list[int]:
    out: list[int] = []
    for part in spec.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi or lo) + 1))
    return out


def main(argv: Iterable[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--controllers", default="reflexes,apf,vfh")
    parser.add_argument("--worlds", default="office_corridor,office_corridor_obstacle,office_corridor_goal2")
    parser.add_argument("--seeds", default="0-4", help="e.g. 0-4 or 0,3")
    parser.add_argument("--trials", type=int, default=2, help="trials per seed")
    parser.add_argument("--max-steps", type=int, default=DEFAULT_MAX_STEPS)
    parser.add_argument("--noise-scale", type=float, default=1.0)
    parser.add_argument("--per-trial", action="store_true", help="also print every trial")
    args = parser.parse_args(list(argv) if argv is not None else None)
    print(f"seeds {args.seeds}, {args.trials} trial(s) per seed, max {args.max_steps} steps, "
          f"noise x{args.noise_scale}")
    print(f"{'world':<26} {'controller':<9} {'success':>8} {'path m':>7} {'/oracle':>7} {'oracle':>6} "
          f"{'coll/tr':>7} {'stops/tr':>8} {'steps':>6}")
    for world in args.worlds.split(","):
        for name in args.controllers.split(","):
            rows = [row for s in _seeds(args.seeds)
                    for row in run_controller(name, world, args.trials, s, args.max_steps,
                                              noise_scale=args.noise_scale)]
            m = summarize(rows)
            print(f"{world:<26} {name:<9} {m['success']:>8.0%} {m['mean_path_m']:>7.2f} {m['ratio']:>7.2f} "
                  f"{m['oracle_m']:>6.2f} {m['collisions']:>7.2f} {m['stops']:>8.2f} {m['mean_steps']:>6.1f}")
            if args.per_trial:
                for r in rows:
                    print(f"    seed {r['seed']} trial {r['trial']}: reached={r['reached']} steps={r['steps']} "
                          f"path={r['path_length_m']:.2f} coll={r['collisions']} stops={r['emergency_stops']} "
                          f"final=({r['final_xy'][0]:.2f},{r['final_xy'][1]:.2f}) "
                          f"coll_at={[(round(x, 1), round(y, 1)) for x, y in r['collision_xy']]}")


if __name__ == "__main__":
    main()
