"""One figure per world of a ``teseo suite`` folder: the learning curve over seeds beside the world's map.

Left: path / oracle per trial, the median over the world's seeds and the band from its 25th to its 75th
percentile (a trial that missed the goal counts as the step limit's ratio, so a miss shows); the
oracle at 1 and the good-seed bar (1.15) as lines. Right: the world (``world_plot.draw_world``) with its
oracle path and the last trial of the median seed (the seed whose last-3 median is the median of
them), which the caller drives again (``teseo plot`` passes
:func:`teseo.experiment.suite_runner.last_trajectory`): the rows keep no trajectories, and a job replays
exactly (same cores, same seeds).

    teseo plot DIR        # DIR holds suite.jsonl: writes DIR/figures/<world>.png
"""

from __future__ import annotations

import json
import statistics
from collections.abc import Callable
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from services.simulator.world import World, load_world
from teseo.analysis.run_folder import read_jsonl
from teseo.analysis.suite_tables import GOOD_RATIO, ROWS_FILE, SUMMARY_FILE


def is_suite_dir(path: str | Path) -> bool:
    return (Path(path) / ROWS_FILE).is_file()


def _world(summary: dict, name: str) -> World:
    """World ``name`` of the suite: its ``source`` in summary.json (a bundled name or a file), else the name."""
    return load_world(summary.get("worlds", {}).get(name, {}).get("source", name))


def _ratio(row: dict) -> float:
    """path / oracle; a missed goal counts as the step limit's ratio (at least the path driven)."""
    ratio = row["path_length_m"] / row["oracle_length_m"]
    return ratio if row["reached"] else max(ratio, row["steps"] * 0.254 / row["oracle_length_m"])


def curve(rows: list[dict]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Trial numbers and the 25th, 50th and 75th percentiles over seeds of each trial's ratio (pure)."""
    trials = sorted({r["trial"] for r in rows})
    per = [[_ratio(r) for r in rows if r["trial"] == t] for t in trials]
    q = np.array([np.percentile(v, [25, 50, 75]) for v in per])
    return np.array(trials), q[:, 0], q[:, 1], q[:, 2]


def median_seed(rows: list[dict], last: int = 3) -> int:
    """The seed whose median ratio over its last ``last`` trials is the (lower) median over seeds."""
    by_seed: dict[int, list[dict]] = {}
    for r in rows:
        by_seed.setdefault(r["seed"], []).append(r)
    score = {s: statistics.median(_ratio(r) for r in sorted(v, key=lambda r: r["trial"])[-last:])
             for s, v in by_seed.items()}
    order = sorted(score, key=lambda s: (score[s], s))
    return order[(len(order) - 1) // 2]


def world_figure(world: World, rows: list[dict], trajectory: list[tuple] | None, seed: int | None):
    """The figure of one world (module docstring)."""
    from teseo.analysis.world_plot import draw_world

    x, q25, q50, q75 = curve(rows)
    seeds = len({r["seed"] for r in rows})
    fig, (left, right) = plt.subplots(1, 2, figsize=(13, 5), gridspec_kw={"width_ratios": [1, 1.2]})
    left.fill_between(x, q25, q75, color="#1f77b4", alpha=0.25, lw=0, label="25-75% of seeds")
    left.plot(x, q50, "o-", color="#1f77b4", label=f"median over {seeds} seeds")
    left.axhline(1.0, ls="--", color="#9467bd", lw=1, label="oracle")
    left.axhline(GOOD_RATIO, ls=":", color="#2ca02c", lw=1, label=f"{GOOD_RATIO}x (good seed)")
    left.set_xlabel("trial")
    left.set_ylabel("path / oracle (a miss: the step limit)")
    left.set_ylim(bottom=0.9)
    left.set_xticks(x if len(x) <= 20 else x[:: max(1, len(x) // 10)])
    left.grid(True, lw=0.3, alpha=0.5)
    left.legend(fontsize=8)
    reached = sum(r["reached"] for r in rows)
    left.set_title(f"{world.name}: {reached}/{len(rows)} reached")
    draw_world(right, world, oracle=True)
    if trajectory:
        xs, ys = zip(*trajectory, strict=True)
        right.plot(xs, ys, "-", color="#1f77b4", lw=1.5, label=f"seed {seed}, trial {int(x.max())}")
        right.legend(fontsize=8, loc="best")
    right.set_aspect("equal")
    fig.tight_layout()
    return fig


Trajectory = Callable[[World, int, dict], "list[tuple[float, float]] | None"]


def plot_suite(suite_dir: str | Path, trajectory: Trajectory | None = None) -> list[Path]:
    """``DIR/figures/<world>.png`` for every world of the suite folder; the paths written.
    ``trajectory(world, seed, settings)``: the last trial's path of a job, if one is to be drawn."""
    suite_dir = Path(suite_dir)
    rows = [r for r in read_jsonl(suite_dir / ROWS_FILE) if r.get("oracle_length_m")]
    summary = json.loads((suite_dir / SUMMARY_FILE).read_text()) if (suite_dir / SUMMARY_FILE).is_file() else {}
    settings = summary.get("settings", {})
    out_dir = suite_dir / "figures"
    out_dir.mkdir(exist_ok=True)
    written = []
    for name in sorted({r["world"] for r in rows}):
        mine = [r for r in rows if r["world"] == name]
        world = _world(summary, name)
        seed = median_seed(mine)
        path = trajectory(world, seed, settings) if trajectory is not None else None
        fig = world_figure(world, mine, path, seed)
        out = out_dir / f"{name}.png"
        fig.savefig(out, dpi=90)
        plt.close(fig)
        written.append(out)
    return written
