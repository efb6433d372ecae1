"""Faults on a real multi-process robot (docs/faults.md): kill -9 a service in the middle of a trial.

The world is a 10 x 3 m hall written by the test (the goal 8.3 m straight ahead, about 33 steps),
so that every trial reaches the goal and a trial lasts long enough to be interrupted at step 5.
"""

from __future__ import annotations

import json
import shutil
import signal
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np

from runtime.bus import Bus
from schemas import Empty, Header, LearnerSnapshot, MotorCommand, SafetyState
from schemas import topics as T
from services.learner import checkpoint
from services.learner.core import Learner
from services.learner.node import LearnerNode, learner_snapshot
from services.options import ServiceOptions
from teseo.experiment.book import TrialBook, TrialSpec
from teseo.experiment.launch import System
from teseo.experiment.runner import RunnerConfig, TrialRunner, TrialSink
from tests.helpers import wait_until

HALL = {"name": "test_hall",
        "walls": [{"a": [0, 0], "b": [10, 0], "thickness": 0.1}, {"a": [10, 0], "b": [10, 3], "thickness": 0.1},
                  {"a": [10, 3], "b": [0, 3], "thickness": 0.1}, {"a": [0, 3], "b": [0, 0], "thickness": 0.1}],
        "posts": [], "boxes": [],
        "start": {"x": 0.7, "y": 1.5, "theta_deg": 0}, "goal": {"x": 9.0, "y": 1.5}, "goal_tolerance": 0.3}
KILL_AT_STEP = 5


def write_hall(folder: Path) -> str:
    path = folder / "test_hall.json"
    path.write_text(json.dumps(HALL))
    return str(path)


def spec(trial: int) -> TrialSpec:
    return TrialSpec(trial=trial, goal=(9.0, 1.5), goal_tolerance_m=0.3, max_steps=80, seed=trial)


class Killer:
    """Kills ``plan[trial]`` with SIGKILL when trial ``trial`` reaches step KILL_AT_STEP (the runner's progress)."""

    def __init__(self, system: System, plan: dict[int, str]):
        self.system, self.plan = system, dict(plan)
        self.killed = threading.Event()

    def __call__(self, book: TrialBook) -> None:
        name = self.plan.get(book.spec.trial)
        if name is not None and book.steps >= KILL_AT_STEP:
            del self.plan[book.spec.trial]
            self.system.launcher.kill(name, signal.SIGKILL)
            self.killed.set()


def _started(system: System) -> Counter:
    return Counter(e.name for e in system.launcher.events if e.kind == "started")


def test_a_killed_learner_leaves_the_robot_still_and_resumes_from_its_checkpoint(tmp_path):
    ckpt = tmp_path / "ckpt"
    options = ServiceOptions(world=write_hall(tmp_path), seed=3, checkpoint_dir=str(ckpt))
    with System(options, respawn=False) as system:  # the test restarts the learner itself
        system.wait_alive(60)
        tester = Bus(system.session, "r1", "tester")
        states: list[SafetyState] = []
        commands: list[MotorCommand] = []
        tester.subscribe(T.SAFETY_STATE, states.append)
        tester.subscribe(T.CMD, commands.append)
        runner = TrialRunner(system.bus, RunnerConfig(stall_timeout_s=120))
        assert runner.run_trial(spec(1))["reached"]
        assert wait_until(lambda: (ckpt / checkpoint.LATEST).exists())

        killer = Killer(system, {2: "learner"})
        records: list[dict] = []
        thread = threading.Thread(target=lambda: records.append(runner.run_trial(spec(2), TrialSink(progress=killer))))
        thread.start()
        try:
            assert killer.killed.wait(30)
            assert wait_until(lambda: any(s.state == "learner_lost" for s in states), 10)
            time.sleep(0.5)  # a motion already commanded before the kill may finish
            before = len(commands)
            time.sleep(1.0)
            assert len(commands) == before  # no new motor command: the robot stays still
            held = checkpoint.load(ckpt)  # nobody writes it while the learner is down
            expected = learner_snapshot(_core(held), Header(robot="r1", trial=0, step=0))

            system.launcher.restart("learner")  # respawn_argv: with --resume
            thread.join(60)
        finally:
            thread.join(60)
        (record,) = records
        assert record["reached"] and record["reason"] == "goal"
        assert record["services_lost"] == {"learner": 1} and "learner_lost" in record["safety_states"]
        assert "--resume" in _cmdline(system.launcher.pid("learner"))
        snap: LearnerSnapshot = tester.query(T.SNAPSHOT, Empty(header=Header(robot="r1", trial=0, step=0)))[0]
        # nothing learned before the checkpoint is lost: every module is there, with at least its exemplars
        assert len(snap.modules) >= len(expected.modules) > 0
        assert all(len(after.exemplars) >= len(before.exemplars)
                   for before, after in zip(expected.modules, snap.modules, strict=False))
        assert snap.steps_done > expected.steps_done and snap.trials_done == expected.trials_done + 1
        tester.close()


def _cmdline(pid: int) -> list[str]:
    return Path(f"/proc/{pid}/cmdline").read_bytes().decode().split("\0")


def _core(state: dict) -> Learner:
    core = Learner()
    core.load_state(state)
    return core


def test_resume_from_a_checkpoint_gives_back_exactly_the_checkpointed_network(tmp_path):
    """The exact half of the comparison above: a learner resumed from the checkpoint answers its snapshot
    query with every module and exemplar of the checkpoint, bit for bit."""
    import zenoh

    from runtime.session import isolated_config
    from services.learner.core import Observation

    core = Learner()
    core.start_trial()
    for k in range(6):
        x = [min(1.0, 0.1 * k + 0.01 * i) for i in range(40)]
        core.observe(Observation(x=np.array(x), goal_distance_m=5.0, travel_deg=0.0))
    core.end_trial()
    checkpoint.save(tmp_path, core.state())
    shutil.copy(tmp_path / checkpoint.LATEST, tmp_path / "copy.ckpt")
    with zenoh.open(isolated_config()) as session:
        node = LearnerNode(Bus(session, "r1", "learner"), ServiceOptions(checkpoint_dir=str(tmp_path),
                                                                         resume=True)).start()
        tester = Bus(session, "r1", "tester")
        try:
            snap = tester.query(T.SNAPSHOT, Empty(header=Header(robot="r1", trial=0, step=0)))[0]
        finally:
            tester.close()
            node.close()
    expected = learner_snapshot(_core(checkpoint.load(tmp_path / "copy.ckpt")), snap.header)
    assert snap == expected and len(snap.modules) > 0


def test_a_killed_simulator_sensing_or_evaluator_is_reported_and_the_run_carries_on_when_it_returns(tmp_path):
    options = ServiceOptions(world=write_hall(tmp_path), seed=4, checkpoint_dir=str(tmp_path / "ckpt"))
    plan = {1: "sensing", 2: "evaluator", 3: "simulator"}
    with System(options, respawn=True) as system:
        system.wait_alive(60)
        runner = TrialRunner(system.bus, RunnerConfig(stall_timeout_s=120))
        killer = Killer(system, plan)
        records = [runner.run_trial(spec(t), TrialSink(progress=killer)) for t in (1, 2, 3, 4)]
        exits = Counter(e.name for e in system.launcher.events if e.kind == "exited")
        started = _started(system)
    # sensing and evaluator rejoin the trial in progress: it reaches the goal
    assert [(r["reason"], r["services_lost"]) for r in records[:2]] == [("goal", {"sensing": 1}),
                                                                        ("goal", {"evaluator": 1})]
    # a body that comes back has lost the trial (pose, step): that one is aborted, the next one runs
    assert records[2]["reason"] == "aborted" and records[2]["services_lost"] == {"simulator": 1}
    assert records[3]["reason"] == "goal" and records[3]["services_lost"] == {}
    # no other service died because a peer went away
    assert exits == Counter(plan.values())
    assert started == Counter({"sensing": 2, "evaluator": 2, "simulator": 2, "safety": 1, "learner": 1})
