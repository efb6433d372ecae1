"""teseo compare (teseo/analysis/suite_compare.py): paired jobs, McNemar's exact test, bootstrap intervals."""

from __future__ import annotations

import json

import pytest

from teseo.analysis.suite_compare import compare, job_metrics, mcnemar_p
from teseo.cli import main


def _job(world: str, seed: int, ratios: list[float], collisions: list[int] | None = None) -> list[dict]:
    """A job's rows as teseo suite writes them (only the keys the table reads); ratio > 9: a miss."""
    collisions = collisions or [0] * len(ratios)
    return [{"world": world, "seed": seed, "trial": t, "reached": r < 9.0, "steps": 40, "path_length_m": 10.0 * r,
             "oracle_length_m": 10.0, "collisions": c, "reflex_steps": 10}
            for t, (r, c) in enumerate(zip(ratios, collisions, strict=True), start=1)]


GOOD = [1.6, 1.1, 1.05, 1.05, 1.05]
SLOW = [1.6, 1.1, 1.3, 1.3, 1.3]


def _runs(b_good: int, jobs: int = 10) -> tuple[list[dict], list[dict]]:
    """A: every job slow; B: the first ``b_good`` jobs good, the rest as A's."""
    a = [r for s in range(jobs) for r in _job("w", s, SLOW)]
    b = [r for s in range(jobs) for r in _job("w", s, GOOD if s < b_good else SLOW)]
    return a, b


def test_mcnemar_exact_p_values():
    assert mcnemar_p(0, 0) == 1.0
    assert mcnemar_p(0, 5) == pytest.approx(2 / 32)  # all five discordant pairs B's: 2 * 0.5^5
    assert mcnemar_p(3, 3) == 1.0
    assert mcnemar_p(1, 9) == pytest.approx(2 * 11 / 1024)


def test_job_metrics_follow_the_suite_tables_rules():
    m = job_metrics(_job("w", 0, GOOD) + _job("w", 1, SLOW, [0, 0, 0, 1, 0]) + _job("w", 2, [1.2, 1.1, 1.1, 9.5, 1.1]))
    assert m[("w", 0)]["good"] == 1.0 and m[("w", 0)]["worse"] == 0.0
    assert m[("w", 1)]["good"] == 0.0 and m[("w", 1)]["collisions"] == 1.0
    assert m[("w", 2)]["reached"] == 4.0 and m[("w", 2)]["good"] == 0.0  # a miss in its last 3 trials
    assert m[("w", 0)]["steps"] == 200.0


def test_a_relapse_is_a_route_lost_after_a_good_trial():
    """Not reached or over 1.5x after a trial within the good bar; a slow start is not one."""
    m = job_metrics(_job("w", 0, [3.0, 1.6, 1.1, 2.0, 9.5, 1.05, 1.4])  # trials 4 and 5 lost the route
                    + _job("w", 1, [1.1, 1.05, 1.4], [0, 1, 0])  # trial 1 was good: 1.4 is no relapse
                    + _job("w", 2, [1.1, 2.0], [1, 0])  # trial 1 collided: it had no route yet
                    + _job("w", 3, GOOD))
    assert [m[("w", s)]["relapses"] for s in range(4)] == [2.0, 0.0, 0.0, 0.0]


def test_a_run_better_on_every_job_is_a_clear_difference_and_one_on_two_jobs_is_not():
    a, b = _runs(b_good=10)
    c = compare(a, b, boot=500)
    good = c.differences[0]
    assert (good.a, good.b, good.diff) == (0.0, 10.0, 10.0) and good.clear
    assert (c.good_a_only, c.good_b_only) == (0, 10) and c.mcnemar_p < 0.01
    a, b = _runs(b_good=2)
    c = compare(a, b, boot=500)
    assert c.differences[0].diff == 2.0 and c.mcnemar_p == pytest.approx(0.5)


def test_identical_runs_differ_by_nothing_and_only_common_jobs_are_compared():
    a, _ = _runs(b_good=0)
    b = a + _job("w", 99, GOOD)
    c = compare(a, b, boot=200)
    assert c.jobs == 10 and (c.only_a, c.only_b) == (0, 1)
    assert all(d.diff == 0.0 and d.low == 0.0 and d.high == 0.0 and not d.clear for d in c.differences)
    with pytest.raises(ValueError, match="no world"):
        compare(a, _job("other", 0, GOOD))


def test_worlds_of_one_seed_each_are_resampled_together_not_left_without_spread():
    a = [r for w in range(20) for r in _job(f"gen_{w}", 0, SLOW)]
    b = [r for w in range(20) for r in _job(f"gen_{w}", 0, GOOD if w < 5 else SLOW)]
    good = compare(a, b, boot=500).differences[0]
    assert good.diff == 5.0 and good.low < 5.0 < good.high


def test_teseo_compare_prints_the_table_and_refuses_a_missing_folder(tmp_path, capsys):
    a, b = _runs(b_good=6)
    for name, rows in (("a", a), ("b", b)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "suite.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert main(["compare", str(tmp_path / "a"), str(tmp_path / "b"), "--boot", "300"]) == 0
    out = capsys.readouterr().out
    assert "10 jobs in both runs" in out and "good in one run only: A 0, B 6" in out
    assert out.splitlines()[2].split()[2:5] == ["0", "6", "+6"]  # good seeds: A, B, B - A
    assert main(["compare", str(tmp_path / "a"), str(tmp_path / "b"), "--boot", "300", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["overall"]["metrics"]["good"]["diff"] == 6.0 and data["overall"]["good_b_only"] == 6
    assert list(data["worlds"]) == ["w"]
    with pytest.raises(SystemExit, match="no suite.jsonl"):
        main(["compare", str(tmp_path / "a"), str(tmp_path / "missing")])
