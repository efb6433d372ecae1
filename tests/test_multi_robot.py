"""Two robots on one Zenoh network learn at the same time, each with its own learner, with no cross-talk.

Robot r1 runs in this process, robot r2 as five OS processes; both are clients of one router. Each
must retrace, trial for trial and step for step, the run it makes alone with the same seed, and its
services must receive exactly the messages of the lone run: nothing of the other robot got in.
"""

from __future__ import annotations

import threading

from services.options import ServiceOptions
from teseo.experiment.launch import System
from teseo.experiment.plan import ExperimentConfig, clearance_for_spec, plan_trials
from teseo.experiment.runner import RunnerConfig, TrialRunner, TrialSink

ROBOTS = {"r1": ServiceOptions(robot="r1", world="tuning_room", seed=1),
          "r2": ServiceOptions(robot="r2", world="office_corridor", seed=2)}


def _plan(options: ServiceOptions):
    return plan_trials(ExperimentConfig(options=options, trials=2, max_steps=40))


def _trials(system: System, options: ServiceOptions, out: dict) -> None:
    runner = TrialRunner(system.bus, RunnerConfig(), clearance_for_spec(options.world))
    steps: list[dict] = []
    plan = _plan(options)
    trials = [runner.run_trial(spec, TrialSink(step_record=steps.append)) for spec in plan]
    runner.settle(plan[-1].trial)
    for t in trials:
        t.pop("wall_s")
    out.update(trials=trials, steps=steps, status=runner.service_status(system.names), alive=system.alive())


def _alone(options: ServiceOptions) -> dict:
    out: dict = {}
    with System(options, inproc=True) as system:
        system.wait_alive(30)
        _trials(system, options, out)
    return out


def test_two_robots_on_one_router_learn_at_once_each_as_it_would_alone(router_endpoint):
    alone = {robot: _alone(options) for robot, options in ROBOTS.items()}
    together: dict[str, dict] = {robot: {} for robot in ROBOTS}
    with System(ROBOTS["r1"], inproc=True, connect=router_endpoint) as r1, \
            System(ROBOTS["r2"], connect=router_endpoint) as r2:
        systems = {"r1": r1, "r2": r2}
        for system in systems.values():
            system.wait_alive(60)
        threads = [threading.Thread(target=_trials, args=(systems[robot], ROBOTS[robot], together[robot]))
                   for robot in ROBOTS]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(180)
    for robot in ROBOTS:
        mine, lone = together[robot], alone[robot]
        assert mine["trials"] and mine["trials"] == lone["trials"], robot
        assert mine["steps"] == lone["steps"], robot
        # every service received exactly what it received alone, and refused nothing
        for name, status in mine["status"].items():
            assert status["received"] == lone["status"][name]["received"], (robot, name)
            assert status["rejected"] == {}, (robot, name, status["rejected"])
        assert mine["alive"] == set(systems[robot].names)  # its own tokens only
