"""`teseo run` and `teseo eval`: the trial runner's bookkeeping, the plan, the run folder, a real short run."""

from __future__ import annotations

import io
import json
import random

import numpy as np
import pytest
import zenoh

from runtime.bus import Bus
from runtime.session import isolated_config
from schemas import (
    Action,
    GroundTruth,
    Header,
    LearnerEvent,
    Pose2D,
    Reinforcement,
    ResetReply,
    ResetRequest,
    Situation,
    StepReport,
    TrialControl,
)
from schemas import topics as T
from services.node import Node
from services.options import ServiceOptions
from teseo.analysis.run_folder import RunFolderExists, create_run_dir, read_jsonl, read_trajectory
from teseo.experiment.book import TrialBook, TrialSpec
from teseo.experiment.plan import ExperimentConfig, Progress, plan_trials, run, trial_line
from teseo.experiment.runner import RunError, RunnerConfig, TrialRunner

R = "r1"


def _h(t: int, n: int) -> Header:
    return Header(robot=R, trial=t, step=n)


def _spec(max_steps: int = 10, trial: int = 1) -> TrialSpec:
    return TrialSpec(trial=trial, goal=(5.0, 0.0), goal_tolerance_m=0.3, max_steps=max_steps, seed=7,
                     oracle_length_m=4.0)


def _truth(t, n, x, path=0.254, collision=False):
    return GroundTruth(header=_h(t, n), pose=Pose2D(x=x, y=0.0, theta_deg=0.0), path_m=path, collision=collision)


def _step_messages(t: int, n: int, *, goal: bool = False, collision: bool = False, stopped: bool = False,
                   source: str = "reflex", path: float = 0.254, modules: int = 1) -> list:
    """What the services publish for step n: Action(n), LearnerEvent(n), StepReport(n), GroundTruth(n+1), Reinf(n),
    and Situation(n+1), coded from the scan after the step (the goal at x = 5, east)."""
    odom = Pose2D(x=0.25 * (n + 1), y=0.0, theta_deg=0.0)
    return [
        Action(header=_h(t, n), direction_deg=10.0 * n, source=source, module=0 if source == "network" else None),
        LearnerEvent(header=_h(t, n), source=source, module=0, pa_deg=22.5, s_deg=1.0, mu=0.1, sigma=0.2,
                     z=-0.2 if n else None, b_j=-1.0 - n, b_i=-0.5 - n, delta=0.3, opportunity="within_expectations",
                     unexperienced=source == "reflex", modules=modules, exemplars=2 * modules),
        StepReport(header=_h(t, n), travelled_m=0.25, commanded_m=0.254, clearance_m=0.4 + 0.01 * n,
                   collision=collision, stopped=stopped, retracted_m=0.05 if stopped else 0.0, substeps=8,
                   odom=odom),
        _truth(t, n + 1, 0.25 * (n + 1), path=path, collision=collision),
        Reinforcement(header=_h(t, n), z=-3.0 if collision else -0.2, components={"step": -0.1},
                      goal_reached=goal, collision=collision, goal_distance_m=1.0),
        Situation(header=_h(t, n + 1), x=[0.5] * 40, goal_distance_m=5.0 - odom.x, goal_bearing_deg=0.0, odom=odom),
    ]


def _final_event(t: int, n: int, modules: int = 1) -> LearnerEvent:
    return LearnerEvent(header=_h(t, n), source="none", z=-0.2, b_j=-0.7, b_i=0.0, delta=0.5,
                        opportunity="within_expectations", goal_update=True, modules=modules, exemplars=2 * modules)


def _trial(t: int = 1, steps: int = 3, **kw) -> list:
    msgs = [_truth(t, 0, 0.0, path=0.0)]
    for n in range(steps):
        msgs += _step_messages(t, n, goal=n == steps - 1, **kw)
    return msgs + [_final_event(t, steps)]


# -- the book (pure) ------------------------------------------------------------------------------------
def test_trial_ends_on_the_goal_only_once_the_learner_has_learned_from_the_last_step():
    book = TrialBook(_spec())
    msgs = _trial(steps=3)
    for msg in msgs[:-1]:
        book.offer(msg)
        assert book.end_reason() is None
    assert book.waiting_after_last_step
    assert book.waiting_for() == "LearnerEvent(step 3)"
    book.offer(msgs[-1])
    assert book.end_reason() == "goal"


def test_step_limit_ends_the_trial_when_the_last_allowed_step_is_reinforced():
    book = TrialBook(_spec(max_steps=2))
    for msg in [_truth(1, 0, 0.0, 0.0), *_step_messages(1, 0)]:
        book.offer(msg)
    assert book.terminal is None
    for msg in [*_step_messages(1, 1), _final_event(1, 2)]:
        book.offer(msg)
    assert book.end_reason() == "step_limit"


@pytest.mark.parametrize("seed", range(5))
def test_any_arrival_order_gives_the_same_rows_records_and_summary(seed):
    in_order = TrialBook(_spec())
    msgs = _trial(steps=4, collision=False)
    rows, records = [], []
    for msg in msgs:
        in_order.offer(msg)
        rows += in_order.pop_trajectory_rows()
        records += in_order.pop_step_records()
    shuffled = list(msgs)
    random.Random(seed).shuffle(shuffled)
    book = TrialBook(_spec())
    rows2, records2 = [], []
    for msg in shuffled:
        book.offer(msg)
        rows2 += book.pop_trajectory_rows()
        records2 += book.pop_step_records()
    assert [r["step"] for r in rows2] == list(range(5)) and rows2 == rows
    assert [r["step"] for r in records2] == list(range(4)) and records2 == records
    assert book.end_reason() == in_order.end_reason() == "goal"
    assert book.summary("goal", 0.0) == in_order.summary("goal", 0.0)


def test_the_summary_judges_the_goal_on_the_true_position_and_reports_the_belief_error():
    book = TrialBook(_spec(max_steps=10))  # the goal at x = 5; the robot believes it arrived at x = 0.75
    for msg in _trial(steps=3):
        book.offer(msg)
    s = book.summary(book.end_reason(), 0.0)
    assert (s["reason"], s["believed_reached"], s["reached"], s["false_arrival"], s["failure"]) == \
        ("goal", True, False, True, "false_arrival")
    assert s["final_goal_distance_m"] == pytest.approx(5.0 - 0.75)
    assert s["final_belief_error_m"] == pytest.approx(0.0) and s["judged_on"] == "truth"


def test_a_trajectory_row_waits_for_the_odometry_of_its_step_and_carries_it_beside_the_truth():
    book = TrialBook(_spec())
    truth0, *step0 = _trial(steps=1)[:6]
    book.offer(truth0)
    [row0] = book.pop_trajectory_rows()
    assert (row0["odom_x"], row0["odom_y"]) == (row0["x"], row0["y"])  # odometry := truth at the reset
    truth1 = next(m for m in step0 if isinstance(m, GroundTruth))
    book.offer(truth1)
    assert book.pop_trajectory_rows() == []  # StepReport(0), whose odometry row 1 shows, has not come
    book.offer(next(m for m in step0 if isinstance(m, StepReport)))
    [row1] = book.pop_trajectory_rows()
    assert row1["step"] == 1 and row1["odom_x"] == pytest.approx(0.25)


def test_the_default_step_limit_scales_with_the_worlds_oracle():
    from services.simulator.oracle import MIN_STEP_LIMIT, step_limit_for

    short, long_ = plan_trials(ExperimentConfig(trials=1), oracle=lambda w: 9.7), \
        plan_trials(ExperimentConfig(trials=1), oracle=lambda w: 30.0)
    assert short[0].max_steps == MIN_STEP_LIMIT == 400  # the office: 10 x 9.7 m is 382 steps
    assert long_[0].max_steps == step_limit_for(30.0) == 1182  # ceil(10 x 30 / 0.254)
    assert plan_trials(ExperimentConfig(trials=1, max_steps=50))[0].max_steps == 50


def test_the_believed_goal_comes_from_the_situation_of_the_steps_own_scan_even_after_a_stale_copy():
    def situation(odom_x: float, goal_distance: float) -> Situation:  # the goal straight ahead (east)
        return Situation(header=_h(1, 1), x=[0.5] * 40, goal_distance_m=goal_distance, goal_bearing_deg=0.0,
                         odom=Pose2D(x=odom_x, y=0.0, theta_deg=0.0))

    book = TrialBook(_spec(max_steps=1))
    for msg in _trial(steps=1):
        if not isinstance(msg, Situation):
            book.offer(msg)
    book.offer(situation(0.0, 9.0))  # a stale copy: another step's odometry, and first
    assert book.end_reason() is None  # the trial waits for the situation after its last step
    book.offer(situation(0.25, 2.0))  # the real one: StepReport(0)'s odometry
    assert book.summary(book.end_reason(), 0.0)["believed_goal_world"] == pytest.approx([2.25, 0.0])


def test_the_trial_ends_only_once_the_situation_after_its_last_step_has_come():
    """The judgement reads where the robot last believed the goal (the beacon may have moved it): a trial
    judged before that situation arrived would depend on arrival order (it did, under load)."""
    book = TrialBook(_spec(max_steps=2))
    msgs = _trial(steps=2)
    final = [m for m in msgs if isinstance(m, Situation) and m.header.step == 2]
    for msg in msgs:
        if msg not in final:
            book.offer(msg)
    assert book.end_reason() is None and book.waiting_after_last_step
    assert book.waiting_for() == "Situation(step 2) from step 1's scan"
    book.offer(*final)
    assert book.end_reason() == "goal" and not book.waiting_after_last_step


def test_a_step_without_its_situation_keeps_the_last_believed_goal_not_the_true_one():
    from services.evaluator.outcome import BeliefTrack

    track = BeliefTrack(goal=(5.0, 0.0), tolerance_m=0.3)
    track.add((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert track.believed_goal == (5.0, 0.0)  # at first: the trial's goal
    track.add((0.25, 0.0, 0.0), (0.25, 0.0, 0.0), (4.0, 1.0))  # the beacon moved it
    track.add((0.5, 0.0, 0.0), (0.5, 0.0, 0.0))  # no situation for this step
    assert track.believed_goal == (4.0, 1.0)


def test_messages_of_another_trial_and_duplicates_are_dropped_and_counted():
    book = TrialBook(_spec(trial=2))
    assert not book.offer(_truth(1, 0, 0.0))
    assert book.offer(_truth(2, 0, 0.0))
    assert not book.offer(_truth(2, 0, 0.0))
    assert book.dropped == {"GroundTruth:other_trial": 1, "GroundTruth:duplicate": 1}
    assert len(book.pop_trajectory_rows()) == 1


def test_summary_counts_ground_truth_path_collisions_stops_reflexes_and_the_final_network():
    book = TrialBook(_spec(max_steps=3), clearance=lambda x, y: 1.0 - 0.1 * x)
    msgs = [_truth(1, 0, 0.0, 0.0), *_step_messages(1, 0, source="reflex", modules=1),
            *_step_messages(1, 1, source="network", collision=True, stopped=True, path=0.30, modules=2),
            *_step_messages(1, 2, source="network", modules=3), _final_event(1, 3, modules=3)]
    for msg in msgs:
        book.offer(msg)
    assert book.end_reason() == "step_limit"
    s = book.summary("step_limit", 1.5)
    assert s["path_length_m"] == pytest.approx(0.254 + 0.30 + 0.254)  # retraction included in GroundTruth.path_m
    assert s["path_ratio"] == pytest.approx(s["path_length_m"] / 4.0)
    assert (s["steps"], s["collisions"], s["emergency_stops"], s["reflex_steps"], s["network_steps"]) == \
        (3, 1, 1, 1, 2)
    assert (s["modules"], s["exemplars"], s["reached"], s["reason"], s["seed"]) == (3, 6, False, "step_limit", 7)
    assert s["min_clearance_m"] == pytest.approx(1.0 - 0.1 * 0.75)
    assert s["min_sensed_clearance_m"] == pytest.approx(0.4)
    assert s["start"] == {"x": 0.0, "y": 0.0, "theta_deg": 0.0} and s["wall_s"] == 1.5


def test_a_step_record_joins_the_decision_its_outcome_and_what_was_learned_from_it():
    book = TrialBook(_spec())
    for msg in _trial(steps=2):
        book.offer(msg)
    first, last = book.pop_step_records()
    assert (first["source"], first["direction_deg"], first["pa_deg"], first["unexperienced"]) == \
        ("reflex", 0.0, 22.5, True)
    assert (first["z"], first["x"], first["path_m"], first["collision"]) == (-0.2, 0.25, 0.254, False)
    assert (first["b_j"], first["b_i"], first["opportunity"]) == (-2.0, -1.5, "within_expectations")  # event 1
    assert (last["b_j"], last["b_i"], last["goal_update"], last["goal_reached"]) == (-0.7, 0.0, True, True)


def test_an_aborted_trial_still_writes_its_incomplete_steps():
    book = TrialBook(_spec())
    for msg in [_truth(1, 0, 0.0, 0.0), *_step_messages(1, 0)[:3]]:  # no GroundTruth(1), no Reinforcement(0)
        book.offer(msg)
    assert book.pop_step_records() == []
    assert "GroundTruth, Reinforcement after step 0" in book.waiting_for()
    (record,) = book.pop_step_records(force=True)
    assert record["step"] == 0 and record["z"] is None and record["x"] is None


# -- the plan ------------------------------------------------------------------------------------------
def test_default_plan_numbers_trials_from_one_each_with_its_own_seed_and_the_world_goal():
    plan = plan_trials(ExperimentConfig(trials=3, max_steps=50, options=ServiceOptions(seed=4)))
    assert [s.trial for s in plan] == [1, 2, 3]
    assert len({s.seed for s in plan}) == 3
    assert all(s.goal == (8.6, 4.9) and s.world is None and s.max_steps == 50 and s.mode == "learn" for s in plan)
    assert plan[0].oracle_length_m == pytest.approx(9.697, abs=1e-3)


def test_obstacle_scenario_puts_the_obstacle_world_in_then_takes_it_out():
    plan = plan_trials(ExperimentConfig(scenario="obstacle", phases=(2, 1, 2)))
    assert [(s.phase, s.world) for s in plan] == [("learn", "office_corridor")] * 2 + \
        [("obstacle", "office_corridor_obstacle")] + [("clear", "office_corridor")] * 2
    assert plan[2].oracle_length_m > plan[0].oracle_length_m


def test_goal_change_scenario_goes_to_goal_b_and_back_to_a_in_the_same_world():
    plan = plan_trials(ExperimentConfig(scenario="goal-change", phases=(1, 2, 1)))
    assert [s.goal for s in plan] == [(8.6, 4.9), (0.8, 4.9), (0.8, 4.9), (8.6, 4.9)]
    assert {s.world for s in plan} == {"office_corridor"}
    assert plan[1].oracle_length_m == pytest.approx(6.316, abs=1e-3)


# -- the run folder and progress -------------------------------------------------------------------------
def test_an_existing_run_is_never_overwritten(tmp_path):
    create_run_dir(tmp_path / "run")
    (tmp_path / "run" / "trials.jsonl").write_text("{}\n")
    with pytest.raises(RunFolderExists, match="never overwritten"):
        create_run_dir(tmp_path / "run")


def test_a_torn_last_line_is_skipped_when_reading(tmp_path):
    path = tmp_path / "trials.jsonl"
    path.write_text('{"trial": 1}\n{"trial": 2}\n{"tri')
    assert read_jsonl(path) == [{"trial": 1}, {"trial": 2}]


def test_progress_prints_one_line_per_trial_and_plain_step_lines_off_a_terminal():
    out, err = io.StringIO(), io.StringIO()
    progress = Progress(2, out=out, err=err, every=2)
    book = TrialBook(_spec(max_steps=10))
    for msg in _trial(steps=3):
        book.offer(msg)
        progress.step(book)
    assert err.getvalue() == "  trial 1: step 2/10, path 0.25 m\n"  # GroundTruth(2) comes after StepReport(1)
    record = book.summary("goal", 0.5)
    progress.trial_done(record)
    assert out.getvalue() == trial_line(record, 2) + "\n"
    assert "goal" in trial_line(record) and "(0.19x oracle 4.00)" in trial_line(record)


# -- the driver over Zenoh, with stand-in services ---------------------------------------------------------
class FollowsTrials(Node):
    def setup(self) -> None:
        self.bus.subscribe(T.TRIAL, self.on_trial)

    def on_trial(self, msg: TrialControl) -> None:
        if msg.event == "start" and self.name != "stuck":
            self.trial = msg.header.trial


class RefusesResets(FollowsTrials):
    def setup(self) -> None:
        super().setup()
        self.bus.queryable(T.RESET, lambda req: ResetReply(header=self.header(req.header.trial, 0), ok=False,
                                                          detail="pose overlaps walls[3]"))


@pytest.fixture
def stand_ins():
    session = zenoh.open(isolated_config())
    nodes = []

    def start(cls, name):
        node = cls(Bus(session, R, name))
        node.name = name
        nodes.append(node.start())

    start.nodes = nodes
    yield session, start
    for node in nodes:
        node.close()
    session.close()


def test_the_barrier_names_the_service_that_does_not_reach_the_trial(stand_ins):
    session, start = stand_ins
    start(FollowsTrials, "sensing")
    start(FollowsTrials, "stuck")
    runner = TrialRunner(Bus(session, R, "runner"), RunnerConfig(barrier_timeout_s=0.3,
                                                                  barrier_services=("sensing", "stuck", "nobody")))
    with pytest.raises(RunError, match=r"not at trial 1: stuck \(reports trial 0\), nobody \(no reply\)"):
        runner.run_trial(_spec())
    runner.bus.close()


class SafetyWithoutLearner(FollowsTrials):
    """Reports learner_lost, as safety does until it sees the learner's token, for ``ready_after`` queries."""

    ready_after = 3

    def setup(self) -> None:
        super().setup()
        self.state, self.queries, self.trial_when_ready = "learner_lost", 0, None

    def _status(self, request):
        self.queries += 1
        if self.queries > self.ready_after and self.state != "ok":
            self.state, self.trial_when_ready = "ok", self.trial
        return super()._status(request)


def test_a_trial_starts_only_once_safety_has_seen_the_learner(stand_ins):
    session, start = stand_ins
    start(SafetyWithoutLearner, "safety")
    runner = TrialRunner(Bus(session, R, "runner"), RunnerConfig(barrier_timeout_s=5, barrier_services=("safety",)))
    with pytest.raises(RunError, match="no reply to body/reset"):  # no body: past the barrier, the reset fails
        runner.run_trial(_spec())
    safety = start.nodes[-1]
    assert safety.trial_when_ready == 0 and safety.trial == 1  # ready before the trial's start reached it
    runner.bus.close()


def test_a_service_that_stays_not_ready_stops_the_run_naming_its_state(stand_ins):
    session, start = stand_ins
    start(SafetyWithoutLearner, "safety")
    start.nodes[-1].ready_after = 10**9
    runner = TrialRunner(Bus(session, R, "runner"), RunnerConfig(barrier_timeout_s=0.3,
                                                                  barrier_services=("safety", "nobody")))
    with pytest.raises(RunError, match=r"trial 1: not ready after 0.3 s: safety reports learner_lost$"):
        runner.run_trial(_spec())
    runner.bus.close()


def test_a_refused_reset_stops_the_run_with_the_body_s_reason(stand_ins):
    session, start = stand_ins
    start(RefusesResets, "simulator")
    runner = TrialRunner(Bus(session, R, "runner"), RunnerConfig(barrier_services=("simulator",)))
    with pytest.raises(RunError, match="refused the reset: pose overlaps walls"):
        runner.run_trial(_spec())
    assert isinstance(_spec().reset_request(R), ResetRequest)
    runner.bus.close()


def _info_body(beacon_range_m):
    """A stand-in body that tells body/info whether it has a beacon sensor, and refuses resets."""
    from schemas import Point2D, WorldInfo
    from services.robot import NOMAD

    class Body(RefusesResets):
        def setup(self) -> None:
            super().setup()
            self.bus.queryable(T.INFO, lambda req: WorldInfo(
                header=self.header(0, 0), simulated=False, world="w", robot_radius_m=NOMAD.radius_m,
                step_m=NOMAD.step_m, sensor_angles_deg=NOMAD.ranger_angles_deg.tolist(),
                bumper_angles_deg=NOMAD.bumper_angles_deg.tolist(), sonar_range_m=list(NOMAD.sonar_range_m),
                ir_range_m=list(NOMAD.ir_range_m), start=Pose2D(x=0.0, y=0.0, theta_deg=0.0),
                goal=Point2D(x=5.0, y=0.0), goal_tolerance_m=0.3, stepping="lockstep",
                beacon_range_m=beacon_range_m))
    return Body


@pytest.mark.parametrize("beacon_range_m, expected", [(None, False), (5.0, True)])
def test_a_beacon_trial_tells_sensing_to_wait_for_readings_only_if_the_body_has_the_sensor(
        stand_ins, beacon_range_m, expected):
    from dataclasses import replace

    session, start = stand_ins
    start(_info_body(beacon_range_m), "simulator")
    starts: list[TrialControl] = []
    tester = Bus(session, R, "tester")
    tester.subscribe(T.TRIAL, lambda msg: starts.append(msg) if msg.event == "start" else None)
    runner = TrialRunner(Bus(session, R, "runner"), RunnerConfig(barrier_services=("simulator",)))
    with pytest.raises(RunError, match="refused the reset"):
        runner.run_trial(replace(_spec(), beacon=True))  # the plan says the goal is a beacon
    from tests.helpers import wait_until

    assert wait_until(lambda: bool(starts), timeout=5) and starts[0].beacon is expected
    runner.bus.close()
    tester.close()


# -- the real thing: a short in-process run, then eval from its checkpoint -----------------------------------
TRIAL_KEYS = {"trial", "reached", "steps", "path_length_m", "oracle_length_m", "collisions", "emergency_stops",
              "reflex_steps", "modules", "exemplars", "min_clearance_m", "wall_s", "seed", "world", "controller"}
STEP_KEYS = {"trial", "step", "source", "module", "pa_deg", "s_deg", "mu", "sigma", "z", "b_j", "b_i", "delta",
             "opportunity", "unexperienced", "reason", "goal_update", "modules", "exemplars"}


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "short"
    config = ExperimentConfig(options=ServiceOptions(seed=3), trials=2, max_steps=15, out=str(out), inproc=True)
    result = run(config, out=io.StringIO(), err=io.StringIO())
    return out, result


def test_a_short_run_writes_every_output_with_its_keys(short_run):
    out, result = short_run
    trials = read_jsonl(out / "trials.jsonl")
    assert [t["trial"] for t in trials] == [1, 2] and result.aborted == 0
    assert all(TRIAL_KEYS <= set(t) for t in trials)
    assert all(t["reason"] in ("goal", "step_limit") for t in trials)
    steps = read_jsonl(out / "steps.jsonl")
    assert len(steps) == sum(t["steps"] for t in trials)
    assert all(STEP_KEYS <= set(s) for s in steps)
    reflex, network = {"unexperienced", "loop_escape", "remembered_bump"}, {"own", "borrowed", "stay", "grown_from_neighbour"}
    assert all(s["reason"] in (reflex if s["source"] == "reflex" else network) for s in steps)
    assert steps[0]["reason"] == "unexperienced"  # nothing learned yet
    for t in trials:
        rows = read_trajectory(out / "trajectories" / f"trial_{t['trial']:03d}.csv")
        assert [r["step"] for r in rows] == list(range(t["steps"] + 1))
        assert sum(r["path_m"] for r in rows) == pytest.approx(t["path_length_m"])
    config = json.loads((out / "config.json").read_text())
    assert config["config"]["options"]["seed"] == 3 and len(config["plan"]) == 2
    assert (out / "checkpoint" / "learner.ckpt").is_file()
    services = json.loads((out / "services.json").read_text())
    assert set(services) == {"simulator", "sensing", "safety", "evaluator", "learner"}
    for png in ("map.png", "learning_curve.png", "policy_field.png"):
        assert (out / png).stat().st_size > 10_000


def test_eval_runs_the_greedy_policy_of_the_checkpoint_from_random_office_starts(short_run, tmp_path):
    from teseo.analysis.free_space import start_region
    from teseo.experiment.greedy_eval import evaluate

    out, result = short_run
    report = evaluate(out, starts=2, max_steps=8, inproc=True, out=tmp_path / "eval", quiet=True, plots=False)
    saved = json.loads((tmp_path / "eval" / "eval.json").read_text())
    assert saved["starts"] == 2 and len(saved["episodes"]) == 2
    assert {"success_rate", "spl", "mean_path_ratio"} <= set(saved)
    assert 0.0 <= report["spl"] <= report["success_rate"] <= 1.0
    from shapely.geometry import Point

    from services.simulator.world import load_world

    region = start_region(load_world("office_corridor"))
    assert all(region.contains(Point(e["start"]["x"], e["start"]["y"])) for e in saved["episodes"])
    trials = read_jsonl(tmp_path / "eval" / "trials.jsonl")
    assert {t["mode"] for t in trials} == {"greedy"}
    # The learner started from the checkpoint and, greedy, did not grow: the run's final network size.
    assert {t["modules"] for t in trials} == {result.trials[-1]["modules"]}


def test_spl_weights_each_success_by_oracle_over_path():
    from teseo.analysis.navigation_metrics import metrics, spl

    episodes = [{"reached": True, "path_length_m": 10.0, "oracle_length_m": 8.0, "collisions": 0, "steps": 40},
                {"reached": True, "path_length_m": 7.0, "oracle_length_m": 8.0, "collisions": 0, "steps": 30},
                {"reached": False, "path_length_m": 3.0, "oracle_length_m": 8.0, "collisions": 1, "steps": 99}]
    assert spl(episodes) == pytest.approx((0.8 + 1.0 + 0.0) / 3)
    m = metrics(episodes)
    assert m["success_rate"] == pytest.approx(2 / 3) and m["mean_path_ratio"] == pytest.approx((1.25 + 7 / 8) / 2)


def test_sampled_starts_are_in_the_office_and_clear_of_obstacles():
    from services.robot import NOMAD
    from services.simulator.world import load_world
    from teseo.analysis.free_space import sample_starts
    from teseo.experiment.plan import clearance_function

    world = load_world("office_corridor")
    gap = clearance_function(world)
    starts = sample_starts(world, 30, np.random.default_rng(1))
    assert all(y < 4.0 and x < 6.5 for (x, y, _), _ in starts)  # the office and its alcove, not the corridor
    assert all(gap(x, y) >= NOMAD.safety_distance_m for (x, y, _), _ in starts)
    assert all(length >= np.hypot(world.goal.x - x, world.goal.y - y) - 1e-9 for (x, y, _), length in starts)


# -- the command line ------------------------------------------------------------------------------------------
def test_run_options_become_the_experiment_config():
    from teseo.cli import build_parser
    from teseo.commands.run import config_from_args

    args = build_parser().parse_args(["run", "--scenario", "obstacle", "--phases", "4,2,1", "--seed", "9",
                                      "--inproc", "--stall-timeout", "5", "--no-plots"])
    config = config_from_args(args)
    assert (config.scenario, config.phases, config.options.seed, config.inproc, config.plots) == \
        ("obstacle", (4, 2, 1), 9, True, False)
    assert (config.trials, config.max_steps, config.out, config.runner.stall_timeout_s) == (15, None, None, 5.0)


def test_eval_and_plot_commands_parse_and_plot_redraws_a_run(short_run, capsys):
    from teseo.cli import build_parser, main

    args = build_parser().parse_args(["eval", "--checkpoint", "runs/x", "--starts", "7", "--inproc"])
    assert (args.checkpoint, args.starts, args.world, args.seed, args.inproc, args.max_steps) == \
        ("runs/x", 7, "office_corridor", 0, True, 400)
    out, _ = short_run
    assert main(["plot", str(out), "--no-policy"]) == 0
    assert "learning_curve.png" in capsys.readouterr().out


def test_eval_and_plot_help_need_no_service_module(subprocess_env):
    import subprocess
    import sys
    from pathlib import Path

    blocked = ("import sys\nfrom importlib.abc import MetaPathFinder\n"
               "class Block(MetaPathFinder):\n"
               "    def find_spec(self, name, path=None, target=None):\n"
               "        if name.split('.')[0] in ('zenoh', 'pybullet', 'matplotlib') or name.split('.')[:2] in [\n"
               "                ['services', s] for s in ('simulator', 'sensing', 'safety', 'evaluator', 'learner')]:\n"
               "            raise ImportError(name)\n"
               "sys.meta_path.insert(0, Block())\nfrom teseo.cli import main\nsys.exit(main(sys.argv[1:]))\n")
    root = Path(__file__).resolve().parent.parent
    for command in ("eval", "plot"):
        result = subprocess.run([sys.executable, "-c", blocked, command, "--help"], env=subprocess_env, cwd=root,
                                capture_output=True, text=True, timeout=30, check=False)
        assert result.returncode == 0, result.stderr
        assert result.stdout.startswith(f"usage: teseo {command}")


def test_the_zenoh_run_drives_the_same_trajectories_as_the_cores_composed_locally(short_run):
    """LocalRobot + the learner core, stepped by hand with the run's seeds, retrace the run exactly."""
    from services.learner.core import Feedback, Learner, Observation
    from services.local_robot import LocalRobot
    from services.simulator.core import trial_seed

    out, _ = short_run
    seed, max_steps = 3, 15
    robot = LocalRobot("office_corridor", seed=seed)
    learner = Learner(rng=np.random.default_rng(seed))
    try:
        for trial in (1, 2):
            _, truth, situation = robot.start_trial(trial, max_steps=max_steps, seed=trial_seed(seed, trial))
            learner.start_trial("learn")
            poses, feedback, n = [truth.pose], None, 0
            while True:
                act = n < max_steps and not (feedback is not None and feedback.goal_reached)
                decision = learner.observe(Observation.from_situation(situation), feedback, act).decision
                if decision is None:
                    break
                step = robot.step(decision.direction_deg)
                poses.append(step.truth.pose)
                situation, feedback, n = step.situation, Feedback.from_reinforcement(step.reinforcement), n + 1
            learner.end_trial()
            rows = read_trajectory(out / "trajectories" / f"trial_{trial:03d}.csv")
            assert [(r["x"], r["y"], r["theta_deg"]) for r in rows] == [(p.x, p.y, p.theta_deg) for p in poses]
    finally:
        robot.close()
