"""Trajectories of the baselines over a world map (docs/baselines.md's figures).

``.venv/bin/python -m teseo.analysis.baseline_plots office_corridor docs/img/baselines_office_corridor.png``
draws one trial of each controller (seed 0, trial 1) with the oracle path and marks the collisions.
"""

from __future__ import annotations

import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from services.local_robot import DEFAULT_MAX_STEPS, run_controller
from services.simulator.world import load_world
from teseo.analysis.world_plot import draw_world

COLOURS = {"reflexes": "#ff7f0e", "apf": "#d62728", "vfh": "#1f77b4"}


def plot(world_name: str, out: str, controllers: list[str], seed: int = 0, trial: int = 1,
         max_steps: int = DEFAULT_MAX_STEPS) -> None:
    world = load_world(world_name)
    fig, ax = plt.subplots(figsize=(10, 5.5))
    draw_world(ax, world, oracle=True, inflated=True)
    for name in controllers:
        row = run_controller(name, world, trial, seed, max_steps, trajectory=True)[-1]
        xs, ys = [p[0] for p in row["trajectory"]], [p[1] for p in row["trajectory"]]
        outcome = f"{row['path_length_m']:.1f} m" if row["reached"] else f"not reached in {row['steps']} steps"
        ax.plot(xs, ys, "-", lw=1.2, color=COLOURS.get(name), label=f"{name}: {outcome}, "
                f"{row['collisions']} collision(s)", zorder=5)
        for x, y in row["collision_xy"]:
            ax.plot([x], [y], "x", color=COLOURS.get(name), ms=9, mew=2, zorder=6)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(f"{world.name}: baselines, seed {seed}, trial {trial} (x = collision)")
    ax.grid(True, lw=0.3, alpha=0.5)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    print(out)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("world")
    parser.add_argument("out")
    parser.add_argument("--controllers", default="reflexes,apf,vfh")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--trial", type=int, default=1)
    args = parser.parse_args(argv)
    plot(args.world, args.out, args.controllers.split(","), args.seed, args.trial)


if __name__ == "__main__":
    main()
