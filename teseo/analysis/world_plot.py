"""Draw a world (and its oracle path) with matplotlib.

``python -m teseo.analysis.world_plot office_corridor docs/img/office_corridor.png``

:func:`draw_world` is reusable: the experiment's trajectory plots draw the map with it.
"""

from __future__ import annotations

import argparse
import sys

import matplotlib
import matplotlib.pyplot as plt
from matplotlib.patches import Circle, PathPatch, Polygon
from matplotlib.path import Path as MplPath
from shapely.geometry.polygon import orient

from services.robot import NOMAD
from services.simulator.oracle import inflated_obstacles, oracle_path, path_length, straight_length_m
from services.simulator.world import Post, World, load_world, obstacle_corners


def _style(obstacle) -> dict:
    if not (obstacle.sonar_visible and obstacle.ir_visible):
        return {"facecolor": "#d62728", "edgecolor": "#d62728"}  # invisible to a ranger
    if obstacle.specular:
        return {"facecolor": "#1f77b4", "edgecolor": "#1f77b4"}
    return {"facecolor": "#555555", "edgecolor": "#333333"}


def draw_world(ax, world: World, *, oracle: bool = False, inflated: bool = False) -> None:
    """Walls, posts and boxes (red: invisible to a ranger, blue: specular), start, goal and tolerance."""
    if inflated:
        geoms = inflated_obstacles(world)
        for poly in getattr(geoms, "geoms", [geoms]):
            # One path with its holes (so a hole does not paint over the obstacles standing in it).
            poly = orient(poly, 1.0)  # holes wind the other way: matplotlib fills by the nonzero rule
            rings = [poly.exterior.coords, *(hole.coords for hole in poly.interiors)]
            path = MplPath.make_compound_path(*(MplPath(list(ring), closed=True) for ring in rings))
            ax.add_patch(PathPatch(path, facecolor="#ffdd99", edgecolor="none", alpha=0.5, zorder=0))
    for _, obstacle in world.obstacles():
        if isinstance(obstacle, Post):
            ax.add_patch(Circle(obstacle.center, max(obstacle.radius, 0.03), zorder=2, **_style(obstacle)))
        else:
            ax.add_patch(Polygon(obstacle_corners(obstacle), closed=True, zorder=2, **_style(obstacle)))
    s, g = world.start, world.goal
    ax.add_patch(Circle((s.x, s.y), NOMAD.radius_m, facecolor="none", edgecolor="#2ca02c", lw=1.5, zorder=3))
    ax.plot([s.x], [s.y], "o", color="#2ca02c", ms=4, zorder=3)
    ax.add_patch(Circle((g.x, g.y), world.goal_tolerance, facecolor="#2ca02c", alpha=0.25, edgecolor="#2ca02c",
                        zorder=3))
    ax.plot([g.x], [g.y], "*", color="#2ca02c", ms=12, zorder=3)
    if oracle:
        path = oracle_path(world)
        xs, ys = zip(*path, strict=False)
        ax.plot(xs, ys, "--", color="#9467bd", lw=1.5, zorder=4,
                label=f"oracle {path_length(path):.2f} m (straight {straight_length_m(world):.2f} m)")
        ax.legend(loc="lower right", fontsize=8)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("world", help="bundled world name or path to a world JSON file")
    parser.add_argument("out", help="output image (PNG)")
    parser.add_argument("--no-oracle", action="store_true", help="do not draw the oracle path")
    args = parser.parse_args(argv)
    matplotlib.use("Agg")  # a file, no window; here rather than on import, which would break a notebook's backend
    world = load_world(args.world)
    fig, ax = plt.subplots(figsize=(10, 5.5))
    draw_world(ax, world, oracle=not args.no_oracle, inflated=not args.no_oracle)
    ax.set_title(f"{world.name}")
    ax.grid(True, lw=0.3, alpha=0.5)
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
