"""In-process and multi-process runs of the same seed give the same results.

docs/architecture.md, "In-process and multi-process: the same results", says what this rests on.

Lockstep stepping and in-order handling in every service make a run a function of the seed:
the trials, every step's explanation, the trajectories and the learner's checkpoint must be
identical, whether the services share one Zenoh session or run as separate OS processes.
"""

from __future__ import annotations

import io
import json

import pytest

from services.options import ServiceOptions
from teseo.analysis.run_folder import read_jsonl
from teseo.experiment.plan import ExperimentConfig, run

NOT_COMPARED = {"wall_s"}  # the only fields that depend on the clock


def _run(out, inproc: bool):
    config = ExperimentConfig(options=ServiceOptions(seed=5), trials=2, max_steps=20, out=str(out), inproc=inproc,
                              plots=False)
    return run(config, out=io.StringIO(), err=io.StringIO())


def _strip(records: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in NOT_COMPARED} for r in records]


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    base = tmp_path_factory.mktemp("equivalence")
    _run(base / "inproc", True)
    _run(base / "processes", False)
    return base / "inproc", base / "processes"


def test_inproc_and_multiprocess_runs_write_identical_trials(both):
    inproc, processes = both
    a, b = read_jsonl(inproc / "trials.jsonl"), read_jsonl(processes / "trials.jsonl")
    assert [t["reason"] for t in a] != ["aborted", "aborted"]
    assert len(a) == 2 and _strip(a) == _strip(b)


def test_inproc_and_multiprocess_runs_explain_every_step_identically(both):
    inproc, processes = both
    assert read_jsonl(inproc / "steps.jsonl") == read_jsonl(processes / "steps.jsonl")
    for name in ("trial_001.csv", "trial_002.csv"):
        assert (inproc / "trajectories" / name).read_text() == (processes / "trajectories" / name).read_text()


def test_inproc_and_multiprocess_runs_leave_the_same_learned_network(both):
    inproc, processes = both
    assert (inproc / "checkpoint" / "learner.ckpt").read_bytes() == \
        (processes / "checkpoint" / "learner.ckpt").read_bytes()
    services = [json.loads((d / "services.json").read_text()) for d in both]
    assert all(not s["rejected"] for status in services for s in status.values())  # nothing dropped in either
