"""A service that dies comes back: the launcher respawns it, the learner with ``--resume``."""

from __future__ import annotations

import signal
import sys
import uuid
from pathlib import Path

import pytest

from runtime.launcher import ChildSpec, Launcher
from services.options import ServiceOptions
from teseo.experiment.launch import System


def _cmdline(pid: int) -> list[str]:
    return Path(f"/proc/{pid}/cmdline").read_bytes().decode().split("\0")[:-1]


def _sleeper(*marks: str) -> list[str]:
    return [sys.executable, "-c", "import time; time.sleep(120)", *marks]


def test_a_respawned_or_restarted_child_runs_its_respawn_argv_and_the_first_start_does_not():
    tag = uuid.uuid4().hex
    spec = ChildSpec("learner", _sleeper(tag), respawn=True, backoff_s=0.01,
                     respawn_argv=_sleeper(tag, "--resume"))
    with Launcher([spec]) as launcher:
        first = launcher.pid("learner")
        assert _cmdline(first)[-1] == tag
        launcher.kill("learner", signal.SIGKILL)
        assert launcher.wait_for(lambda ev: [e.kind for e in ev if e.name == "learner"].count("started") == 2)
        assert _cmdline(launcher.pid("learner"))[-2:] == [tag, "--resume"]
        assert _cmdline(launcher.restart("learner"))[-2:] == [tag, "--resume"]


def test_system_resumes_respawned_services_only_when_the_run_has_a_checkpoint_folder(tmp_path):
    argv = ["python", "-m", "teseo", "service", "learner"]
    with_ckpt = System(ServiceOptions(checkpoint_dir=str(tmp_path)))
    assert with_ckpt.respawn_argv(argv) == [*argv, "--resume"]
    assert System(ServiceOptions()).respawn_argv(argv) is None  # nothing to resume from
    assert System(ServiceOptions(checkpoint_dir=str(tmp_path), resume=True)).respawn_argv(argv) is None


# -- teseo run: the learner killed in trial 3 of 6 ------------------------------------------------

HALL = {"name": "test_hall",
        "walls": [{"a": [0, 0], "b": [10, 0], "thickness": 0.1}, {"a": [10, 0], "b": [10, 3], "thickness": 0.1},
                  {"a": [10, 3], "b": [0, 3], "thickness": 0.1}, {"a": [0, 3], "b": [0, 0], "thickness": 0.1}],
        "posts": [], "boxes": [],
        "start": {"x": 0.7, "y": 1.5, "theta_deg": 0}, "goal": {"x": 9.0, "y": 1.5}, "goal_tolerance": 0.3}


def _children(parent: int, *words: str) -> list[int]:
    """Pids of the live children of ``parent`` whose command line holds every one of ``words``."""
    found = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            stat = (proc / "stat").read_text()
            argv = _cmdline(int(proc.name))
        except (FileNotFoundError, ProcessLookupError, PermissionError):
            continue
        fields = stat[stat.rindex(")") + 2:].split()
        if int(fields[1]) == parent and fields[0] != "Z" and all(w in argv for w in words):
            found.append(int(proc.name))
    return found


def _wait(predicate, timeout: float):
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.01)
    return predicate()


def test_teseo_run_respawns_a_learner_killed_in_trial_3_with_resume_and_every_trial_reaches_the_goal(
        tmp_path, subprocess_env):
    import json
    import os
    import subprocess

    from services.learner import checkpoint
    from services.learner.core import Learner

    world = tmp_path / "test_hall.json"
    world.write_text(json.dumps(HALL))
    out = tmp_path / "run"
    run = subprocess.Popen([sys.executable, "-m", "teseo", "--log-level", "WARNING", "run", f"--world={world}",
                            "--trials=6", "--max-steps=80", "--seed=5", f"--out={out}", "--no-plots"],
                           env=subprocess_env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        third = out / "trajectories" / "trial_003.csv"
        if not _wait(lambda: third.exists() and len(third.read_text().splitlines()) > 5, 90):
            run.kill()
            pytest.fail(f"trial 3 never ran; teseo run said: {run.communicate()[1][-3000:]}")
        (learner,) = _children(run.pid, "service", "learner")
        os.kill(learner, signal.SIGKILL)
        held = Learner()
        held.load_state(checkpoint.load(out / "checkpoint"))  # the last checkpoint: trial 2's end
        back = _wait(lambda: [p for p in _children(run.pid, "service", "learner") if p != learner], 30)
        assert back and "--resume" in _cmdline(back[0])
        _, stderr = run.communicate(timeout=120)
    finally:
        if run.poll() is None:
            run.kill()
            run.communicate()
    assert run.returncode == 0, stderr[-3000:]
    trials = [json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()]
    assert [t["reason"] for t in trials] == ["goal"] * 6
    assert trials[2]["services_lost"] == {"learner": 1}
    assert all(t["services_lost"] == {} for t in trials if t["trial"] != 3)
    modules = held.counts()["modules"]
    assert modules == trials[1]["modules"] > 0  # the checkpoint is trial 2's final network
    later = [s["modules"] for s in map(json.loads, (out / "steps.jsonl").read_text().splitlines())
             if s["trial"] >= 3 and s["modules"] is not None]
    assert later and min(later) >= modules  # never below what the last checkpoint held
