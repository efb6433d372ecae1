"""The plots of a run folder (PNG): ``teseo plot DIR`` redraws them all.

Importing this module leaves matplotlib's backend alone (a notebook keeps its inline one); the ``teseo``
command picks Agg for itself (``MPLBACKEND``, teseo/cli.py), and matplotlib falls back to Agg wherever
there is no display.

* ``map.png``: the world (grey walls, blue specular walls, red: obstacles the rangers cannot
  see), start, goal, the oracle path (dashed), the first and the last trajectory (the
  paper's Figs. 3-4), collisions marked with a red x;
* ``map_phases.png`` (scenarios only): per phase, its world and goal with the phase's first
  and last trajectory;
* ``learning_curve.png``: path length per trial, the oracle as a line, unreached trials
  hollow, collisions marked; below, collisions, emergency stops and the reflexes' share of
  the steps per trial; scenario phases shaded;
* ``policy_field.png`` (TESEO only): the paper's Fig. 5, the greedy move of the final
  network from a grid of locations in the office and the first part of the corridor,
  facing the goal (blue: the network chose it, orange: a reflex did). The moves are also
  written to ``policy_field.csv``.
"""

from __future__ import annotations

import argparse
import csv
import logging
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import MaxNLocator

from teseo.analysis.free_space import start_region
from teseo.analysis.run_folder import (
    CHECKPOINT,
    TRIALS,
    read_config,
    read_trajectory,
    read_trials,
    trajectory_path,
)
from teseo.analysis.tables import plural

log = logging.getLogger("teseo.analysis.plots")

FIRST_COLOUR, LAST_COLOUR = "#ff7f0e", "#1f77b4"
NETWORK_COLOUR, REFLEX_COLOUR = "#1f77b4", "#ff7f0e"
PHASE_COLOURS = ("#ffffff", "#fff2cc", "#e2f0d9", "#deebf7")
ARROW_M = 0.254  # the Nomad's step: one move


# -- helpers ------------------------------------------------------------------------------------------


def _world(name: str, goal: dict | None = None):
    from services.simulator.world import Goal, load_world

    world = load_world(name)
    if goal is not None and (goal["x"], goal["y"]) != (world.goal.x, world.goal.y):
        world = world.model_copy(update={"goal": Goal(x=goal["x"], y=goal["y"])})
    return world


def _plan(config: dict) -> list[dict]:
    return config.get("plan", [])


def _base_world(config: dict) -> str:
    return config.get("config", {}).get("options", {}).get("world", "office_corridor")


def _trial_world(config: dict, trial: dict) -> str:
    """The world source (bundled name or path) trial ``trial`` ran in."""
    for spec in _plan(config):
        if spec["trial"] == trial["trial"]:
            return spec.get("world") or _base_world(config)
    return _base_world(config)


def _draw_trajectory(ax, rows: list[dict], colour: str, label: str) -> None:
    """The true path (solid) and, where the rows have it, the believed one (dotted: dead reckoning), so that the
    drift shows; collisions as red x."""
    if not rows:
        return
    xs, ys = [r["x"] for r in rows], [r["y"] for r in rows]
    ax.plot(xs, ys, "-", color=colour, lw=1.6, zorder=5, label=label)
    ax.plot(xs, ys, ".", color=colour, ms=2.5, zorder=5)
    if "odom_x" in rows[-1]:
        drift = math.hypot(rows[-1]["odom_x"] - xs[-1], rows[-1]["odom_y"] - ys[-1])
        ax.plot([r.get("odom_x", r["x"]) for r in rows], [r.get("odom_y", r["y"]) for r in rows], ":",
                color=colour, lw=1.2, zorder=4, label=f"  believed (odometry), {drift:.2f} m off at the end")
    hits = [r for r in rows if r["collision"]]
    if hits:
        ax.plot([r["x"] for r in hits], [r["y"] for r in hits], "x", color="#d62728", ms=8, mew=2, zorder=6)


def _trial_label(trial: dict) -> str:
    ratio = f", {trial['path_ratio']:.2f}x oracle" if trial.get("path_ratio") else ""
    hits = f", {plural(trial['collisions'], 'collision')}" if trial["collisions"] else ""
    reached = "" if trial["reached"] else f", not reached ({trial.get('failure') or trial['reason']})"
    return f"trial {trial['trial']}: {trial['path_length_m']:.2f} m{ratio}{hits}{reached}"


# -- map ----------------------------------------------------------------------------------------------------

def plot_map(run_dir: str | Path, trials: list[dict] | None = None, config: dict | None = None) -> Path:
    """``map.png``: the world, the oracle path, the first and the last trajectory."""
    from teseo.analysis.world_plot import draw_world

    run_dir = Path(run_dir)
    config = read_config(run_dir) if config is None else config
    trials = read_trials(run_dir) if trials is None else trials
    first = trials[0] if trials else None
    world = _world(_trial_world(config, first) if first else _base_world(config), first["goal"] if first else None)
    fig, ax = plt.subplots(figsize=(11, 6))
    draw_world(ax, world, oracle=True, inflated=False)
    shown = [first, trials[-1]] if len(trials) > 1 else trials
    for trial, colour in zip(shown, (FIRST_COLOUR, LAST_COLOUR), strict=False):
        _draw_trajectory(ax, read_trajectory(trajectory_path(run_dir, trial["trial"])), colour, _trial_label(trial))
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(f"{world.name}: first and last trajectory (red x: collision)")
    ax.grid(True, lw=0.3, alpha=0.5)
    fig.tight_layout()
    out = run_dir / "map.png"
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _phases(trials: list[dict]) -> list[tuple[str, list[dict]]]:
    phases: list[tuple[str, list[dict]]] = []
    for trial in trials:
        label = trial.get("phase", "")
        if phases and phases[-1][0] == label:
            phases[-1][1].append(trial)
        else:
            phases.append((label, [trial]))
    return phases


def plot_map_phases(run_dir: str | Path, trials: list[dict] | None = None, config: dict | None = None) -> Path:
    """``map_phases.png``: one panel per scenario phase, its world and goal, its first and last trajectory."""
    from teseo.analysis.world_plot import draw_world

    run_dir = Path(run_dir)
    config = read_config(run_dir) if config is None else config
    trials = read_trials(run_dir) if trials is None else trials
    phases = _phases(trials)
    fig, axes = plt.subplots(len(phases), 1, figsize=(11, 4.6 * len(phases)), squeeze=False)
    for ax, (label, group) in zip(axes[:, 0], phases, strict=False):
        world = _world(_trial_world(config, group[0]), group[0]["goal"])
        draw_world(ax, world, oracle=True)
        shown = [group[0], group[-1]] if len(group) > 1 else group
        for trial, colour in zip(shown, (FIRST_COLOUR, LAST_COLOUR), strict=False):
            _draw_trajectory(ax, read_trajectory(trajectory_path(run_dir, trial["trial"])), colour,
                             _trial_label(trial))
        ax.legend(loc="lower right", fontsize=8)
        first, last = group[0]["trial"], group[-1]["trial"]
        ax.set_title(f"phase '{label}' ({world.name}, " + (f"trial {first})" if first == last else
                                                         f"trials {first}-{last})"))
        ax.grid(True, lw=0.3, alpha=0.5)
    fig.tight_layout()
    out = run_dir / "map_phases.png"
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


# -- learning curve ----------------------------------------------------------------------------------------

def plot_learning_curve(run_dir: str | Path, trials: list[dict] | None = None) -> Path:
    """``learning_curve.png``: path length per trial against the oracle; collisions, stops, reflex share."""
    run_dir = Path(run_dir)
    fig = learning_curve_figure(read_trials(run_dir) if trials is None else trials)
    out = run_dir / "learning_curve.png"
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def learning_curve_figure(trials: list[dict]):
    """The figure of :func:`plot_learning_curve` (top: path lengths; bottom: counts and the reflex share)."""
    x = np.array([t["trial"] for t in trials])
    path = np.array([t["path_length_m"] for t in trials])
    oracle = np.array([t["oracle_length_m"] if t.get("oracle_length_m") else np.nan for t in trials])
    reached = np.array([bool(t["reached"]) for t in trials])
    hits = np.array([t["collisions"] for t in trials])
    stops = np.array([t["emergency_stops"] for t in trials])
    reflex = np.array([100.0 * t["reflex_steps"] / t["steps"] if t["steps"] else 0.0 for t in trials])

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 7), sharex=True, gridspec_kw={"height_ratios": [3, 2]})
    phases = _phases(trials)
    if len(phases) > 1:
        for k, (label, group) in enumerate(phases):
            lo, hi = group[0]["trial"] - 0.5, group[-1]["trial"] + 0.5
            for ax in (top, bottom):
                ax.axvspan(lo, hi, color=PHASE_COLOURS[k % len(PHASE_COLOURS)], alpha=0.8, zorder=0, lw=0)
            top.text((lo + hi) / 2, 1.0, label, transform=top.get_xaxis_transform(), ha="center", va="bottom",
                     fontsize=9)
    top.plot(x, path, "-", color="#1f77b4", zorder=3)
    if reached.any():
        top.plot(x[reached], path[reached], "o", color="#1f77b4", zorder=4, label="path length (goal reached)")
    if (~reached).any():
        top.plot(x[~reached], path[~reached], "o", mfc="white", color="#1f77b4", zorder=4,
                 label="path length (goal not reached)")
    if np.isfinite(oracle).any():
        same = np.nanmin(oracle) == np.nanmax(oracle)
        top.hlines(oracle, x - 0.5, x + 0.5, ls="--", color="#9467bd", zorder=2,
                   label=f"oracle ({np.nanmin(oracle):.2f} m)" if same else "oracle (per trial)")
    if hits.any():
        top.plot(x[hits > 0], path[hits > 0], "x", color="#d62728", ms=10, mew=2, zorder=5, label="collision(s)")
        for xi, pi, hi in zip(x[hits > 0], path[hits > 0], hits[hits > 0], strict=False):
            top.annotate(str(hi), (xi, pi), textcoords="offset points", xytext=(6, 4), color="#d62728", fontsize=8)
    top.set_ylabel("path length (m)")
    top.set_ylim(bottom=0)
    top.legend(fontsize=8, loc="best")
    top.set_xlim(x.min() - 0.5, x.max() + 0.5)
    top.grid(True, lw=0.3, alpha=0.5)

    width = 0.38
    bottom.bar(x - width / 2, hits, width, color="#d62728", label="collisions", zorder=3)
    bottom.bar(x + width / 2, stops, width, color="#7f7f7f", label="emergency stops", zorder=3)
    bottom.set_ylabel("count per trial")
    # Counts: whole numbers from 0 up (with none, matplotlib would centre the axis on 0: -0.04 to 0.04).
    bottom.set_ylim(0, max(1, int(max(hits.max(initial=0), stops.max(initial=0)))) * 1.15)
    bottom.yaxis.set_major_locator(MaxNLocator(integer=True))
    share = bottom.twinx()
    share.plot(x, reflex, "s-", color="#ff7f0e", ms=4, label="reflex share of steps (%)")
    share.set_ylim(0, 100)
    share.set_ylabel("reflex steps (%)")
    lines = bottom.get_legend_handles_labels()
    more = share.get_legend_handles_labels()
    bottom.legend(lines[0] + more[0], lines[1] + more[1], fontsize=8, loc="upper right")
    bottom.set_xlabel("trial")
    bottom.grid(True, lw=0.3, alpha=0.5)
    bottom.set_xticks(x if len(x) <= 30 else x[:: max(1, len(x) // 15)])
    top.set_title("learning curve", pad=16 if len(phases) > 1 else 6)
    fig.tight_layout()
    return fig


# -- the policy field (Fig. 5) -------------------------------------------------------------------------------

def learner_from_checkpoint(path: str | Path, seed: int = 0, extra: dict | None = None):
    """A :class:`services.learner.core.Learner` holding the network of a checkpoint (file or folder)."""
    from dataclasses import fields

    from services.learner import checkpoint
    from services.learner.config import LearnerConfig, ReflexConfig
    from services.learner.core import Learner
    from services.sensing.core import SensingConfig

    state = checkpoint.load(path)
    saved = dict(state.get("config", {}))
    known = {f.name for f in fields(LearnerConfig)}
    reflex_known = {f.name for f in fields(ReflexConfig)}
    reflex = {k: v for k, v in dict(saved.pop("reflex", {}) or {}).items() if k in reflex_known}
    dropped = sorted(set(saved) - known)
    if dropped:
        log.warning("checkpoint settings unknown to this learner ignored: %s", ", ".join(dropped))
    config = LearnerConfig.from_dict({**{k: v for k, v in saved.items() if k in known}, "reflex": reflex})
    learner = Learner(config, np.random.default_rng(seed), sensing=SensingConfig.from_extra(extra or {}))
    learner.load_state(state)
    return learner


def policy_field(learner, world, goal: tuple[float, float], points: Sequence[tuple[float, float]], *,
                 seed: int = 0, noise_scale: float = 1.0, extra: dict | None = None) -> list[dict]:
    """The greedy move from each point, the robot facing the goal: one dict per point.

    Each point is a fresh trial of a :class:`services.local_robot.LocalRobot` reset to that pose, so
    the situation is exactly what sensing would code there; the learner decides in greedy
    mode (pa_j + mu, or the reflex when no module classifies the situation).
    """
    from services.learner.core import Observation
    from services.local_robot import LocalRobot
    from services.robot import wrap_deg
    from services.sensing.core import SensingConfig
    from services.simulator.config import SimConfig
    from services.simulator.core import trial_seed

    # at a reset the odometry is the true pose, so the goal vector is exact: the beacon would add only its noise
    extra = {"sim.beacon_range_m": "0", **(extra or {})}
    robot = LocalRobot(world, seed=seed, noise_scale=noise_scale, sim=SimConfig.from_extra(extra),
                       sensing=SensingConfig.from_extra(extra))
    rows = []
    try:
        for i, (x, y) in enumerate(points, 1):
            theta = math.degrees(math.atan2(goal[1] - y, goal[0] - x))
            _, _, situation = robot.start_trial(i, max_steps=1, seed=trial_seed(seed, i), pose=(x, y, theta),
                                                goal=goal, mode="greedy")
            learner.start_trial("greedy")
            decision = learner.observe(Observation.from_situation(situation), None, act=True).decision
            heading = float(wrap_deg(situation.goal_bearing_deg + decision.direction_deg))
            rows.append({"x": x, "y": y, "heading_deg": heading, "direction_deg": decision.direction_deg,
                         "source": decision.source, "module": decision.module})
            robot.end_trial("aborted")
    finally:
        robot.close()
    return rows


def plot_policy_field(run_dir: str | Path, config: dict | None = None, *, spacing_m: float = 0.4,
                      corridor_m: float = 3.0) -> Path | None:
    """``policy_field.png`` and ``policy_field.csv`` from the run's final checkpoint (None without one)."""
    from teseo.analysis.free_space import field_points
    from teseo.analysis.world_plot import draw_world

    run_dir = Path(run_dir)
    config = read_config(run_dir) if config is None else config
    ckpt = run_dir / CHECKPOINT / "learner.ckpt"
    if not ckpt.exists():
        log.info("no checkpoint in %s: no policy field", run_dir)
        return None
    options = config.get("config", {}).get("options", {})
    plan = _plan(config)
    last = plan[-1] if plan else {}
    world = _world(last.get("world") or _base_world(config),
                   {"x": last["goal"][0], "y": last["goal"][1]} if last.get("goal") else None)
    goal = (world.goal.x, world.goal.y)
    seed, extra = int(options.get("seed", 0)), dict(options.get("extra", {}))
    learner = learner_from_checkpoint(ckpt, seed, extra)
    rows = policy_field(learner, world, goal, field_points(world, spacing_m, corridor_m), seed=seed,
                        noise_scale=float(options.get("noise_scale", 1.0)), extra=extra)
    with (run_dir / "policy_field.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=["x", "y", "heading_deg", "direction_deg", "source", "module"])
        writer.writeheader()
        writer.writerows(rows)
    fig, ax = plt.subplots(figsize=(11, 6))
    draw_world(ax, world, oracle=True)
    for source, colour in (("network", NETWORK_COLOUR), ("reflex", REFLEX_COLOUR)):
        group = [r for r in rows if r["source"] == source]
        if not group:
            continue
        px = np.array([r["x"] for r in group])
        py = np.array([r["y"] for r in group])
        h = np.radians([r["heading_deg"] for r in group])
        ax.plot(px, py, "o", mfc="none", color=colour, ms=3.5, zorder=6)
        ax.quiver(px, py, ARROW_M * np.cos(h), ARROW_M * np.sin(h), angles="xy", scale_units="xy", scale=1.0,
                  color=colour, width=0.0028, headwidth=4, zorder=7,
                  label=f"{source}: {len(group)} of {len(rows)} locations")
    trials = learner.trials_done
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(f"greedy move of the network after {plural(trials, 'trial')}, facing the goal (Fig. 5)")
    ax.grid(True, lw=0.3, alpha=0.5)
    fig.tight_layout()
    out = run_dir / "policy_field.png"
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


# -- everything ----------------------------------------------------------------------------------------------

def plot_starts(folder: Path, world, episodes: list[dict]) -> Path:
    """``eval_starts.png``: the sampled starts (green: reached the goal, red: not) and the room they come from."""
    import matplotlib.pyplot as plt  # the backend is the caller's (the CLI picks Agg: teseo/cli.py)

    from teseo.analysis.run_folder import read_trajectory, trajectory_path
    from teseo.analysis.world_plot import draw_world

    fig, ax = plt.subplots(figsize=(11, 6))
    draw_world(ax, world, oracle=True)
    region = start_region(world)
    for poly in getattr(region, "geoms", [region]):
        xs, ys = poly.exterior.xy
        ax.fill(xs, ys, color="#2ca02c", alpha=0.08, lw=0)
    for e in episodes:
        rows = read_trajectory(trajectory_path(folder, e["trial"]))
        colour = "#2ca02c" if e["reached"] else "#d62728"
        _draw_trajectory(ax, rows, colour, None)
        s = e["start"]
        ax.plot([s["x"]], [s["y"]], "o", color=colour, ms=5, zorder=7)
    ok = sum(e["reached"] for e in episodes)
    ax.set_title(f"greedy policy from {len(episodes)} random starts: {ok} reached the goal (green)")
    fig.tight_layout()
    out = folder / "eval_starts.png"
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_run(run_dir: str | Path, *, policy: bool = True) -> list[Path]:
    """Every plot of a run folder; returns the files written."""
    run_dir = Path(run_dir)
    config = read_config(run_dir)
    trials = read_trials(run_dir)
    if not trials:
        raise ValueError(f"{run_dir}: no trials.jsonl records to plot")
    out = [plot_map(run_dir, trials, config), plot_learning_curve(run_dir, trials)]
    if len(_phases(trials)) > 1:
        out.append(plot_map_phases(run_dir, trials, config))
    if policy:
        field = plot_policy_field(run_dir, config)
        if field is not None:
            out.append(field)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="teseo plot", description="redraw the plots of a run folder")
    parser.add_argument("run_dir", metavar="DIR")
    parser.add_argument("--no-policy", action="store_true", help="skip the policy field (needs pybullet)")
    args = parser.parse_args(argv)
    run_dir = Path(args.run_dir)
    if not (run_dir / TRIALS).is_file():
        print(f"teseo plot: {run_dir} is not a run folder (no {TRIALS}; `teseo run --out DIR` writes one)",
              file=sys.stderr)
        return 2
    try:
        paths = plot_run(run_dir, policy=not args.no_policy)
    except (ValueError, KeyError) as exc:  # an empty or foreign trials.jsonl: one line, not a traceback
        print(f"teseo plot: {run_dir}: cannot plot ({type(exc).__name__}: {exc})", file=sys.stderr)
        return 2
    for path in paths:
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
