"""``teseo suite``: the same rows in this process, a Pool and on Dask; the table from hand-made rows; bad
input refused before any folder exists; resume and overwrite."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from services.options import ServiceOptions
from services.simulator.world import WORLDS_DIR
from teseo.analysis import suite_tables
from teseo.cli import main
from teseo.experiment import suite_runner

WORLD = "office_corridor"
SMALL = ["--world", WORLD, "--trials", "2", "--max-steps", "60"]  # 4 trials of 60 steps: ~1 s
KEYS = {"world", "seed", "trial", "reached", "steps", "path_length_m", "oracle_length_m", "collisions",
        "reflex_steps"}


def _run(out: Path, *extra: str, seeds: str = "0-1") -> int:
    return main(["suite", *SMALL, "--seeds", seeds, "--out", str(out), *extra])


@pytest.fixture(scope="module")
def serial(tmp_path_factory) -> str:
    """suite.jsonl of seeds 0-1 run in this process (--workers 1)."""
    out = tmp_path_factory.mktemp("serial") / "run"
    assert _run(out, "--workers", "1") == 0
    return (out / "suite.jsonl").read_text()


def test_rows_hold_every_key_in_world_seed_trial_order(serial):
    rows = [json.loads(line) for line in serial.splitlines()]
    assert [(r["world"], r["seed"], r["trial"]) for r in rows] == [(WORLD, s, t) for s in (0, 1) for t in (1, 2)]
    for row in rows:
        assert KEYS <= row.keys()
        assert "false_arrival" in row  # run_learning_trial's own keys pass through
        assert row["steps"] <= 60 and 0 <= row["reflex_steps"] <= row["steps"]


def test_two_workers_give_the_same_rows(serial, tmp_path, capsys):
    assert _run(tmp_path / "run", "--workers", "2") == 0
    assert (tmp_path / "run" / "suite.jsonl").read_text() == serial
    printed = capsys.readouterr().out
    assert "[2/2] office_corridor seed" in printed  # no terminal: a plain line per job
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["complete"] and summary["arguments"]["workers"] == 2 and summary["rows"] == 4
    rows = [json.loads(line) for line in serial.splitlines()]
    assert summary["worlds"][WORLD] == {"source": WORLD, "max_steps": 60, **suite_tables.world_summary(rows)}


def test_dask_gives_the_same_rows(serial, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        assert _run(tmp_path / "run", "--dask", cluster.scheduler_address) == 0
    assert (tmp_path / "run" / "suite.jsonl").read_text() == serial


def test_resume_runs_only_the_missing_jobs_and_drops_a_torn_job(serial, tmp_path, capsys):
    out = tmp_path / "run"
    assert _run(out, "--workers", "1", seeds="0") == 0
    first_seed = (out / "suite.jsonl").read_text()
    # a crash while seed 1 was being written: its first row, then half a line
    (out / "suite.jsonl").write_text(first_seed + serial.splitlines()[2] + "\n" + '{"world": "off')
    capsys.readouterr()
    assert _run(out, "--workers", "1", "--resume") == 0
    printed = capsys.readouterr().out
    assert "1 jobs kept, 1 to run" in printed and "[2/2] office_corridor seed 1" in printed
    assert (out / "suite.jsonl").read_text() == serial
    # other settings: refused, nothing changed
    assert main(["suite", "--world", WORLD, "--trials", "3", "--max-steps", "60", "--seeds", "0-1",
                 "--out", str(out), "--resume"]) == 2
    assert (out / "suite.jsonl").read_text() == serial


def test_a_non_empty_folder_needs_force(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "suite.jsonl").write_text('{"old": 1}\n')
    assert _run(out, "--workers", "1", seeds="0") == 2
    assert "is not empty" in capsys.readouterr().err
    assert (out / "suite.jsonl").read_text() == '{"old": 1}\n'
    assert _run(out, "--workers", "1", "--force", seeds="0") == 0
    assert [json.loads(line)["seed"] for line in (out / "suite.jsonl").read_text().splitlines()] == [0, 0]


@pytest.mark.parametrize("args, message", [
    (["--world", "no_such_world"], "no bundled world named 'no_such_world'"),
    (["--world", "missing.json"], "world file missing.json does not exist"),
    (["--seeds", "5-2"], "seed range '5-2' is empty"),
    (["--seeds", "a-b"], "is not a seed range"),
    (["--set", "no_such_key=1"], "unknown learner setting 'no_such_key'"),
    (["--set", "sim.no_such_key=1"], "unknown simulator setting 'sim.no_such_key'"),
    (["--set", "epsilon"], "is not KEY=VALUE"),
    (["--controller", "dwa"], "unknown controller 'dwa'"),
    (["--controller", "vfh", "--set", "epsilon=0.1"], "--set applies to --controller teseo or paper only"),
    (["--trials", "0"], "at least one trial"),
    (["--workers", "0"], "--workers 0"),
])
def test_bad_input_is_one_line_and_exit_2_before_any_folder(tmp_path, capsys, args, message):
    out = tmp_path / "never"
    base = ["--world", WORLD, "--seeds", "0-1", "--trials", "2"]  # a case's flags follow (and win)
    assert main(["suite", *base, *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("teseo suite: error: ") and message in err, err
    assert not out.exists()


def test_a_folder_of_worlds_and_a_name_met_twice(tmp_path):
    folder = tmp_path / "worlds"
    folder.mkdir()
    data = json.loads((WORLDS_DIR / f"{WORLD}.json").read_text())
    for name in ("b_world", "a_world"):
        (folder / f"{name}.json").write_text(json.dumps({**data, "name": name}))
    resolved = suite_runner.resolve_worlds([str(folder), "tuning_room"])
    assert [w.name for _, w in resolved] == ["a_world", "b_world", "tuning_room"]  # a folder's files sorted
    shutil.copy(folder / "a_world.json", folder / "c_copy.json")
    with pytest.raises(suite_runner.SuiteError, match="two worlds named 'a_world'"):
        suite_runner.resolve_worlds([str(folder)])
    with pytest.raises(suite_runner.SuiteError, match="holds no"):
        suite_runner.resolve_worlds([str(tmp_path / "worlds" / "..")])


def test_a_baseline_runs_the_same_way(tmp_path):
    out = tmp_path / "run"
    assert main(["suite", "--world", WORLD, "--seeds", "3", "--trials", "1", "--max-steps", "30",
                 "--controller", "reflexes", "--workers", "1", "--out", str(out)]) == 0
    (row,) = [json.loads(line) for line in (out / "suite.jsonl").read_text().splitlines()]
    assert KEYS <= row.keys() and row["controller"] == "reflexes" and "wall_s" not in row
    assert row["reflex_steps"] == row["steps"]  # the reflexes controller is nothing but the reflexes


def _row(seed: int, trial: int, path: float, *, reached: bool = True, collisions: int = 0, steps: int = 10,
         reflex: int = 5) -> dict:
    return {"world": "w", "seed": seed, "trial": trial, "reached": reached, "steps": steps, "path_length_m": path,
            "oracle_length_m": 10.0, "collisions": collisions, "reflex_steps": reflex}


def test_world_summary_of_hand_made_rows():
    rows = [
        # seed 0: good (its last 3 each reached, <= 11.5 m, no collision)
        *[_row(0, t, p) for t, p in enumerate([20.0, 12.0, 11.0, 10.5, 11.5], 1)],
        # seed 1: a collision in trial 4 (not good); reflexes all the way in its last 3
        *[_row(1, t, p, collisions=int(t == 4), reflex=10) for t, p in enumerate([14.0, 12.0, 10.0, 10.0, 10.0], 1)],
        # seed 2: trial 5 not reached (not good), long paths
        *[_row(2, t, p, reached=t != 5, reflex=0) for t, p in enumerate([30.0, 40.0, 13.0, 12.0, 50.0], 1)],
    ]
    s = suite_tables.world_summary(reversed(rows))  # any order
    assert s["seeds"] == 3 and s["trials"] == 15 and s["reached_trials"] == 14
    assert s["reached"] == pytest.approx(14 / 15)
    assert s["trial1_median"] == pytest.approx(2.0)  # trial 1: 2.0, 1.4, 3.0
    assert s["last_median"] == pytest.approx(1.1)  # per seed over trials 3-5: 1.1, 1.0, 1.3
    assert s["good_seeds"] == 1 and s["good_seed_list"] == [0]
    assert s["collisions"] == 1 and s["last_collisions"] == 1
    assert s["reflex_share"] == pytest.approx(0.5)  # per seed: 0.5, 1.0, 0.0
    assert s["oracle_length_m"] == 10.0
    # a bar of 1.10x: seed 0's 11.5 m fails it
    assert suite_tables.world_summary(rows, good_ratio=1.10)["good_seeds"] == 0
    # rows without the count of collisions with what a ranger sees (older rows, a baseline's) have none
    assert s["visible_collisions"] is None
    counted = [{**r, "visible_collisions": r["collisions"]} for r in rows]
    assert suite_tables.world_summary(counted)["visible_collisions"] == 1


def test_a_seed_whose_last_trials_are_longer_than_its_first_is_listed_as_worse():
    rows = [*[_row(0, t, p) for t, p in enumerate([20.0, 12.0, 11.0, 10.5, 11.5], 1)],  # better: 2.0 -> 1.1
            *[_row(1, t, p) for t, p in enumerate([11.0, 12.0, 13.0, 10.0, 14.0], 1)]]  # worse: 1.1 -> 1.3
    per_world = suite_tables.summaries(rows)
    assert per_world["w"]["worse_seeds"] == [{"seed": 1, "trial1": pytest.approx(1.1), "last": pytest.approx(1.3)}]
    assert suite_tables.worse_than_first(per_world) == ["w: seed 1 1.10x -> 1.30x"]
    assert suite_tables.worse_than_first(suite_tables.summaries(rows[:5])) == []


def test_table_is_aligned_one_line_per_world():
    rows = [_row(0, 1, 12.0), {**_row(0, 1, 10.0), "world": "a_much_longer_name"}]
    text = suite_tables.table(suite_tables.summaries(rows))
    lines = text.splitlines()
    assert len(lines) == 3 and len({len(line) for line in lines}) == 1
    assert lines[1].split() == ["w", "1", "100%", "(1/1)", "1.20x", "1.20x", "0/1", "0", "0.50",
                                "0", "/", "0", "/", "0", "/", "0"]


def test_a_step_limit_trial_whose_believed_goal_lies_beyond_a_wall_is_a_phantom_goal():
    from services.simulator.world import load_world

    world = load_world("office_corridor")
    row = {"reached": False, "failure": "step_limit", "final_xy": [8.6, 5.2], "believed_goal_world": [8.6, 6.5]}
    assert suite_runner.failure_cause(row, world) == "phantom_goal"  # north of the corridor's north wall
    assert suite_runner.failure_cause({**row, "believed_goal_world": [8.0, 4.9]}, world) == "step_limit"
    assert suite_runner.failure_cause({**row, "failure": "false_arrival"}, world) == "false_arrival"
    assert suite_runner.failure_cause({"reached": True, "failure": ""}, world) == ""


def test_parse_seeds():
    assert suite_runner.parse_seeds("0-3") == [0, 1, 2, 3]
    assert suite_runner.parse_seeds("7") == [7]
    assert suite_runner.parse_seeds("0-2,9,1") == [0, 1, 2, 9]
    for bad in ("", "-1", "3-1", "x", "1-2-3"):
        with pytest.raises(ValueError):
            suite_runner.parse_seeds(bad)


def test_default_max_steps_is_teseo_runs():
    from services.simulator.oracle import step_limit
    from services.simulator.world import load_world
    from teseo.experiment.plan import ExperimentConfig, plan_trials

    world = load_world("side_door")  # oracle 13.9 m: 10 x its steps is more than the 400 floor
    assert suite_runner.default_max_steps(world) == step_limit(world) == 546
    assert ExperimentConfig().max_steps is None  # teseo run: the same per world
    assert plan_trials(ExperimentConfig(trials=1, options=ServiceOptions(world="side_door")))[0].max_steps == 546


def test_an_unreachable_dask_scheduler_is_refused_before_any_folder(tmp_path, capsys):
    dask = pytest.importorskip("dask")
    out = tmp_path / "never"
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        assert _run(out, "--dask", "tcp://127.0.0.1:1") == 2
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:1" in capsys.readouterr().err
    assert not out.exists()


def _figure_row(seed: int, trial: int, ratio: float, reached: bool = True) -> dict:
    return {"world": "w", "seed": seed, "trial": trial, "reached": reached, "path_length_m": ratio * 10.0,
            "oracle_length_m": 10.0, "steps": int(ratio * 10.0 / 0.254)}


def test_the_suite_figure_curve_is_the_seeds_quartiles_and_a_miss_counts_as_the_step_limit():
    from teseo.analysis.suite_figures import curve, median_seed

    rows = [_figure_row(s, t, r) for s, rs in enumerate([(2.0, 1.2), (3.0, 1.1), (4.0, 1.3)]) for t, r in enumerate(rs, 1)]
    rows.append({**_figure_row(3, 1, 1.5, reached=False), "steps": 400})  # 400 steps of 0.254 m: 10.16 x the oracle
    rows.append(_figure_row(3, 2, 1.0))
    x, q25, q50, q75 = curve(rows)
    assert list(x) == [1, 2]
    assert q50[0] == pytest.approx(3.5) and q75[0] == pytest.approx(4 + 0.25 * 6.16)  # 2, 3, 4, 10.16
    assert q25[1] <= q50[1] <= q75[1] and q50[1] == pytest.approx(1.15)
    assert median_seed(rows, last=1) == 1  # last trials 1.2, 1.1, 1.3, 1.0: the lower median is seed 1's 1.1


def test_teseo_plot_draws_one_figure_per_world_of_a_suite_folder(tmp_path, capsys):
    out = tmp_path / "run"
    assert _run(out, "--workers", "1", seeds="0") == 0
    capsys.readouterr()
    assert main(["plot", str(out)]) == 0
    figure = out / "figures" / f"{WORLD}.png"
    assert capsys.readouterr().out.split() == [str(figure)]
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
