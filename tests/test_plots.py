"""The plots of a run folder, drawn from a tiny synthetic run (no services needed)."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from services.learner import checkpoint
from services.learner.core import Learner
from services.local_robot import LocalRobot, run_learning_trial
from services.robot import NOMAD
from services.simulator.world import load_world
from teseo.analysis.free_space import field_points, start_room
from teseo.analysis.plots import plot_policy_field, plot_run
from teseo.analysis.run_folder import RunWriter
from teseo.experiment.plan import clearance_function


def _trial(t: int, phase: str, path: float, collisions: int, reached: bool = True) -> dict:
    return {"trial": t, "phase": phase, "world": "office_corridor", "reached": reached,
            "reason": "goal" if reached else "step_limit", "steps": 40, "path_length_m": path,
            "oracle_length_m": 9.7, "path_ratio": path / 9.7, "collisions": collisions, "emergency_stops": 1,
            "reflex_steps": 10, "modules": 5, "exemplars": 9, "min_clearance_m": 0.1, "wall_s": 0.5,
            "goal": {"x": 8.6, "y": 4.9}}


@pytest.fixture
def synthetic_run(tmp_path):
    """Three trials in two phases, each a straight line from the start with a collision on the first."""
    plan = [{"trial": t, "world": "office_corridor", "goal": [8.6, 4.9]} for t in (1, 2, 3)]
    with RunWriter(tmp_path) as writer:
        writer.write_config({"config": {"options": {"world": "office_corridor", "seed": 0, "extra": {}}},
                             "plan": plan})
        for t, phase, path, hits in ((1, "learn", 13.0, 2), (2, "learn", 11.0, 0), (3, "obstacle", 10.2, 0)):
            writer.trials.write(_trial(t, phase, path, hits, reached=t != 2))
            for n in range(10):
                writer.trajectory_row(t, {"step": n, "x": 0.8 + 0.3 * n, "y": 0.8 + 0.1 * n * t, "theta_deg": 10.0,
                                          "path_m": 0.254 if n else 0.0, "collision": t == 1 and n == 4})
    return tmp_path


def test_plot_run_draws_the_map_the_learning_curve_and_the_phases(synthetic_run):
    written = plot_run(synthetic_run)
    names = sorted(p.name for p in written)
    assert names == ["learning_curve.png", "map.png", "map_phases.png"]  # no checkpoint: no policy field
    assert all(p.stat().st_size > 10_000 for p in written)


def _tiny_checkpoint(directory) -> None:
    """A learner that drove 12 steps from the start (reflexes, growth, some learning), checkpointed."""
    robot = LocalRobot("office_corridor", seed=0)
    learner = Learner(rng=np.random.default_rng(0))
    run_learning_trial(robot, learner, 1, 12, seed=0)
    robot.close()
    checkpoint.save(directory, learner.state())


def test_policy_field_draws_the_greedy_move_from_every_grid_location(synthetic_run):
    _tiny_checkpoint(synthetic_run / "checkpoint")
    out = plot_policy_field(synthetic_run, spacing_m=0.4)
    assert out is not None and out.stat().st_size > 10_000
    with (synthetic_run / "policy_field.csv").open() as f:
        rows = list(csv.DictReader(f))
    world = load_world("office_corridor")
    assert len(rows) == len(field_points(world, 0.4))
    assert {r["source"] for r in rows} <= {"reflex", "network"} and any(r["source"] == "network" for r in rows)
    for r in rows:  # the arrow is the move: the goal direction plus the chosen direction
        goal = np.degrees(np.arctan2(4.9 - float(r["y"]), 8.6 - float(r["x"])))
        assert (float(r["heading_deg"]) - goal - float(r["direction_deg"]) + 180.0) % 360.0 - 180.0 == \
            pytest.approx(0.0, abs=1e-6)


def test_the_field_covers_the_office_and_the_first_part_of_the_corridor_only():
    world = load_world("office_corridor")
    gap = clearance_function(world)
    points = field_points(world, 0.4, corridor_m=3.0)
    assert all(gap(x, y) > 0.0 for x, y in points)  # no pose overlaps an obstacle
    office = [p for p in points if p[1] < 4.0]
    corridor = [p for p in points if p[1] > 4.0]
    assert office and corridor
    assert max(x for x, _ in corridor) < 6.5  # the first part: within 3 m of the doorway (x 2.6-3.4)
    room = start_room(world)
    assert room.bounds[3] < 4.0 + NOMAD.radius_m  # the room stops at the doorway


def test_plot_command_redraws_a_run(synthetic_run, capsys):
    from teseo.analysis.plots import main

    assert main([str(synthetic_run), "--no-policy"]) == 0
    assert "learning_curve.png" in capsys.readouterr().out
    json.loads((synthetic_run / "config.json").read_text())


def test_count_axes_are_whole_numbers_from_zero_even_with_no_collision():
    import matplotlib.pyplot as plt

    from teseo.analysis.plots import learning_curve_figure

    for hits in (0, 3):
        fig = learning_curve_figure([{**_trial(t, "learn", 12.0, hits), "emergency_stops": 0} for t in (1, 2)])
        counts = fig.axes[1]
        low, high = counts.get_ylim()
        assert low == 0 and high >= max(hits, 1)
        assert all(float(tick).is_integer() for tick in counts.get_yticks())
        plt.close(fig)


def test_plurals():
    from teseo.analysis.plots import plural

    assert [plural(n, "trial") for n in (0, 1, 2)] == ["0 trials", "1 trial", "2 trials"]


def test_plot_on_a_folder_that_is_not_a_run_is_one_line_and_exit_2(tmp_path, capsys):
    from teseo.analysis.plots import main

    assert main([str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"teseo plot: {tmp_path} is not a run folder (no trials.jsonl; `teseo run --out DIR` writes one)"


def test_importing_the_plots_leaves_the_backend_alone(subprocess_env):
    import subprocess
    import sys

    probe = ("import matplotlib; matplotlib.use('svg'); import teseo.analysis.plots, teseo.analysis.world_plot; "
             "import matplotlib.pyplot as plt; print(matplotlib.get_backend())")
    env = {k: v for k, v in subprocess_env.items() if k != "MPLBACKEND"}
    done = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, timeout=60,
                          check=True)
    assert done.stdout.strip() == "svg"
