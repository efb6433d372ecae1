"""Why late trials miss: the diagnosis of issue 6's unmet bar, rerunnable.

Runs TESEO exactly as ``bench/seed_runs.py`` does (same cores, seeds and per-trial seeds) on
``office_corridor`` and looks at the last ``--late`` trials of every seed: how many are longer than
1.15x the oracle, how many of those drove into the dead-end strip east of the doorway (below the
corridor wall, toward the alcove) and which rule chose the step that entered it (``Decision.reason``:
a reflex in an ``unexperienced`` situation, the module's ``own`` pa, a ``borrowed`` one, a
``loop_escape``, ...), which rule chose each colliding step, which door post each collision of any
trial was at, the reflexes' share of the steps in each part of the world over the second half of the
trials, and, for the situations below the doorway that no module classified in that half, how far the
nearest module's exemplar was and how much of that the infrared, the sonar and the goal inputs make
each alone.

    .venv/bin/python bench/late_trials.py --seeds 0-59 --trials 10 [--late 3] [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import math
import sys
from collections import Counter
from multiprocessing import Pool
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np

from services.simulator.world import load_world
from teseo.experiment.route_diagnosis import (
    PARTS,
    POST_NEAR_M,
    WORLD,
    add_diagnosis_arguments,
    diagnosis_jobs,
    run_seed,
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_diagnosis_arguments(parser, seeds="0-59")
    args = parser.parse_args()
    overrides = dict(args.set)
    with Pool(args.workers) as pool:
        rows = [r for seed_rows in pool.map(run_seed, diagnosis_jobs(args)) for r in seed_rows]
    late = [r for r in rows if r["late"]]
    missed = [r["ratio"] > 1.15 or not r["reached"] for r in late]
    bad = [r for r, miss in zip(late, missed, strict=False) if miss]
    strip = [r for r in bad if r["strip"]]
    print(f"{WORLD}, seeds {args.seeds[0]}..{args.seeds[-1]}, trials {args.trials - args.late + 1}-{args.trials} "
          f"of {args.trials}, overrides {overrides or 'none'}")
    print(f"late trials {len(late)}; longer than 1.15x the oracle (or step limit): {len(bad)}")
    print(f"  of those, into the strip east of the doorway: {len(strip)}; the entering step chosen by: "
          + ", ".join(f"{k} {v}" for k, v in Counter(r["strip"] for r in strip).most_common()))
    others = sorted(round(r["ratio"], 2) for r in bad if not r["strip"])
    print(f"  the others: {len(others)}, ratios {others}")
    print(f"  late trials within 1.15x that entered the strip: {sum(1 for r, miss in zip(late, missed, strict=False) if r['strip'] and not miss)}")
    collided = Counter(reason for r in late for reason, _, _ in r["collisions"])
    print(f"collisions in the late trials: {sum(collided.values())}, chosen by: "
          + ", ".join(f"{k} {v}" for k, v in collided.most_common()))
    west, east = sorted(load_world(WORLD).posts, key=lambda p: p.center[0])  # the doorway's two posts
    near = Counter()
    at_east = []  # the true positions of the collisions at the east post
    for r in rows:
        for _, x, y in r["collisions"]:
            d = {name: math.hypot(x - p.center[0], y - p.center[1]) for name, p in (("west post", west),
                                                                                  ("east post", east))}
            nearest = min(d, key=d.get)
            near[nearest if d[nearest] < POST_NEAR_M else "elsewhere"] += 1
            if nearest == "east post" and d[nearest] < POST_NEAR_M:
                at_east.append((x, y))
    print(f"collisions in all trials: {sum(near.values())}; true position within {POST_NEAR_M} m of a door post: "
          + ", ".join(f"{k} {v}" for k, v in near.most_common()))
    if at_east:
        q = np.percentile(at_east, [0, 50, 100], axis=0)
        print(f"  at the east post (x {east.center[0]:.3f}), the centre after the colliding step: x {q[0, 0]:.2f}-"
              f"{q[2, 0]:.2f} (median {q[1, 0]:.2f}), y {q[0, 1]:.2f}-{q[2, 1]:.2f} (median {q[1, 1]:.2f})")
    second = Counter()
    for r in rows:
        if r["trial"] > args.trials // 2:
            second.update(r["zones"])
    print(f"reflex share of the steps in trials {args.trials // 2 + 1}-{args.trials}, by where the step ended:")
    for name in ("office", "doorway", "strip", "corridor"):
        reflex, total = second[(name, "reflex")], second[(name, "reflex")] + second[(name, "network")]
        print(f"  {name:9s} {reflex:5d} / {total:5d}  {reflex / max(total, 1):4.0%}")
    new = [near for r in rows for near in r["new_below_door"]]
    if new:
        q = {key: np.percentile([n[key] for n in new], [25, 50, 75]) for key in ("widths", *PARTS)}
        print(f"unexperienced situations below the doorway in trials {args.trials // 2 + 1}-{args.trials}: {len(new)}; "
              f"the nearest exemplar of a module is {q['widths'][1]:.2f} field widths away (quartiles "
              f"{q['widths'][0]:.2f}-{q['widths'][2]:.2f}); alone, the differences in "
              + ", ".join(f"{name} {q[name][1]:.2f}" for name in PARTS) + " (medians)")


if __name__ == "__main__":
    main()
