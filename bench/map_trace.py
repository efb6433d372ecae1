"""What the learner's map held when the robot turned away: a picture of one trial, rerunnable.

Runs TESEO on ``--world`` with ``--seed`` as ``teseo suite`` does (the same cores and seeds), and for
trial ``--trial`` draws, over the world, at one step of that trial:

* the trial map's infrared echoes (orange) and bumps (red x), in the odometry frame;
* the map guard's way to the goal from every point (``TrialMap.cost_to_go`` with ``Weighing.for_guard``;
  white where the map holds the way blocked), with 1 m contours;
* the true path so far (blue), the believed one (green, dotted), and the next ``--ahead`` believed steps
  (magenta).

The step is ``--step K``, or with ``--box X0,X1,Y0,Y1`` the last step whose true position was inside that
box (where the robot left a room, say). Prints the step, its true and believed position and the reasons of
the steps around it.

    .venv/bin/teseo worlds generate --seed 109 --kind mixed --out runs/gen_mixed_109.json
    .venv/bin/python bench/map_trace.py --world runs/gen_mixed_109.json --seed 0 --trial 1 \\
        --box 3.3,6.6,0,2.9 --out docs/notes/img/2026-12-25-gen_mixed_109.png
"""

from __future__ import annotations

import argparse
import copy
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from services.learner.core import Learner
from services.learner.trial_map import Weighing
from teseo.analysis.world_plot import draw_world
from teseo.experiment.suite_runner import configs_from_settings, resolve_worlds, run_learner_seed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", required=True, help="a bundled name or a world file")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--trial", type=int, default=1, help="the trial drawn (the ones before it are run first)")
    at = ap.add_mutually_exclusive_group(required=True)
    at.add_argument("--step", type=int, help="the step drawn (1 = the first)")
    at.add_argument("--box", help="X0,X1,Y0,Y1: the last step whose true position is inside")
    ap.add_argument("--ahead", type=int, default=60, help="believed steps drawn after it")
    ap.add_argument("--noise-scale", type=float, default=1.0, help="the simulator's noise, scaled")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a learner setting, or sim.KEY=VALUE a simulator one (as teseo suite --set)")
    ap.add_argument("--out", required=True, help="the PNG written")
    args = ap.parse_args()
    box = [float(v) for v in args.box.split(",")] if args.box else None
    if box is not None and len(box) != 4:
        ap.error("--box takes X0,X1,Y0,Y1")

    world = resolve_worlds([args.world])[0][1]
    config, sim = configs_from_settings(args.set)
    truth: list[tuple[float, float]] = [(world.start.x, world.start.y)]  # where each observation was taken
    believed: list = []  # each observation of the trial drawn
    reasons: list[str] = []
    kept: dict = {}
    learner: list[Learner] = []

    def on_observe(trial: int, obs) -> None:
        if trial == args.trial:
            believed.append(obs)

    def on_step(trial: int, decision, step) -> None:
        if trial != args.trial:
            return
        reasons.append(decision.reason)
        k = len(reasons)  # the decision taken on observation k (1 = the first), from truth[k - 1]
        x, y = truth[k - 1]
        inside = box is not None and box[0] < x < box[1] and box[2] < y < box[3]
        if inside or k == args.step:
            kept.update(step=k, map=copy.deepcopy(learner[0].trial_map), obs=believed[-1])
        truth.append((step.truth.pose.x, step.truth.pose.y))

    rows = run_learner_seed(world, args.seed, args.trial, None, args.noise_scale, config, sim, on_step=on_step,
                            on_observe=on_observe, on_learner=learner.append)
    for row in rows:
        print(f"trial {row['trial']}: reached {row['reached']}, {row['steps']} steps")
    if not kept or kept["map"] is None:
        raise SystemExit("no such step in the trial (or the learner keeps no map)")

    k, trial_map, obs = kept["step"], kept["map"], kept["obs"]
    here = (float(obs.odom[0]), float(obs.odom[1]))
    b = math.radians(obs.goal_bearing_deg)
    goal = (here[0] + obs.goal_distance_m * math.cos(b), here[1] + obs.goal_distance_m * math.sin(b))
    print(f"step {k}: true {truth[k - 1][0]:.2f}, {truth[k - 1][1]:.2f}; believed {here[0]:.2f}, {here[1]:.2f}")
    print("reasons around it:", reasons[max(0, k - 8):k + 8])

    ends = np.asarray([end for wall in world.walls for end in (wall.a, wall.b)])
    (x0, y0), (x1, y1) = ends.min(axis=0) - 0.5, ends.max(axis=0) + 0.5
    xs, ys = np.meshgrid(np.arange(x0, x1, 0.05), np.arange(y0, y1, 0.05))
    points = np.stack([xs.ravel(), ys.ravel()], axis=1)
    with np.errstate(invalid="ignore"):
        way = trial_map.cost_to_go(goal, points, here, Weighing.for_guard(config.reflex)).reshape(xs.shape)
    way = np.where(np.isfinite(way), way, np.nan)

    fig, ax = plt.subplots(figsize=(11, 7))
    draw_world(ax, world)
    mesh = ax.pcolormesh(xs, ys, way, cmap="viridis", alpha=0.55, shading="auto")
    fig.colorbar(mesh, label="the guard's way to the goal (m, weighed)")
    ax.contour(xs, ys, np.nan_to_num(way, nan=1e3), levels=np.arange(0.0, np.nanmax(way), 1.0), colors="w",
               linewidths=0.3)
    cell = trial_map.cell_m
    for cells, size, colour, marker in (([c for c, n in trial_map.ir.items() if n > 0], 3, "orange", "o"),
                                        (sorted(trial_map.bumps), 15, "red", "x")):
        if cells:
            at_ = np.asarray(cells) * cell + cell / 2
            ax.scatter(at_[:, 0], at_[:, 1], s=size, c=colour, marker=marker)
    true_path = np.asarray(truth[:k])  # up to where observation k was taken
    seen_path = np.asarray([o.odom[:2] for o in believed[:k]])
    ahead = np.asarray([o.odom[:2] for o in believed[k:k + args.ahead]]).reshape(-1, 2)
    ax.plot(true_path[:, 0], true_path[:, 1], "b-", lw=0.7, label="true path")
    ax.plot(seen_path[:, 0], seen_path[:, 1], "g:", lw=1, label="believed path")
    ax.plot(ahead[:, 0], ahead[:, 1], "m-", lw=1.5, label=f"the next {len(ahead)} steps, believed")
    ax.plot(*goal, "r*", ms=14, label="goal, believed")
    ax.plot(*here, "ko", label=f"step {k}, believed")
    ax.set_title(f"{world.name}, seed {args.seed}, trial {args.trial}, step {k}")
    ax.legend(fontsize=7, loc="lower right")
    fig.savefig(args.out, dpi=80, bbox_inches="tight")
    print("wrote", args.out)


if __name__ == "__main__":
    main()
