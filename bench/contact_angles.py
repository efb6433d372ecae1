"""Where on the body the robot meets the door posts: one line per collision with a post, then a summary.

Runs TESEO as ``teseo suite`` does (the same cores and seeds) on each ``--world`` for seeds 0..``--seeds``-1
and ``--trials`` trials, and for each collision with an invisible post prints the angle (deg, from the
step's heading, counter-clockwise) at which the post stands from the body's centre, by the truth, and the
one the bumpers report (``StepReport.contact_deg``). The summary gives the median and 75th percentile of
the true angle's size and the share over 30 deg: how far off a bump placed straight ahead would be
(docs/notes/2026-12-25-bump-at-contact.md):

    .venv/bin/python bench/contact_angles.py --world side_door --world go_south --world narrow_doorway --seeds 4
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from services.robot import wrap_deg
from teseo.experiment.suite_runner import configs_from_settings, resolve_worlds, run_learner_seed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", action="append", required=True, help="a bundled name or a world file (repeatable)")
    ap.add_argument("--seeds", type=int, default=4, help="seeds 0..N-1")
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a learner setting, or sim.KEY=VALUE a simulator one (as teseo suite --set)")
    args = ap.parse_args()
    if args.seeds < 1 or args.trials < 1:
        ap.error("--seeds and --trials count from 1")
    config, sim = configs_from_settings(args.set)
    angles: list[float] = []
    for name, world in resolve_worlds(args.world):
        obstacles = dict(world.obstacles())
        for seed in range(args.seeds):

            def on_step(trial: int, decision, step, name=name, seed=seed, obstacles=obstacles) -> None:
                if not step.report.collision:
                    return
                pose = step.truth.pose
                for hit in step.truth.hit:
                    if not hit.startswith("posts"):
                        continue
                    cx, cy = obstacles[hit].center
                    bearing = math.degrees(math.atan2(cy - pose.y, cx - pose.x))
                    true = wrap_deg(bearing - pose.theta_deg)
                    angles.append(true)
                    said = step.report.contact_deg
                    print(f"{name} seed {seed} trial {trial} {hit}: the post at {true:6.1f} deg, the bumpers say "
                          f"{'-' if said is None else f'{said:6.1f}'}")

            run_learner_seed(world, seed, args.trials, None, 1.0, config, sim, on_step=on_step)
    if not angles:
        print("no collision with a post")
        return
    size = np.abs(np.asarray(angles))
    print(f"{len(size)} collisions with a post; |angle from the heading|: median {np.median(size):.0f} deg, "
          f"75th percentile {np.percentile(size, 75):.0f} deg, over 30 deg {np.mean(size > 30.0):.0%}")


if __name__ == "__main__":
    main()
