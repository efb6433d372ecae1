"""What the network knew where a late trial left the route: each entry into the strip, traced.

For every late trial (the last ``--late``) that drives into the dead-end strip east of the doorway
(``bench/route_diagnosis.py``'s zones), the three steps up to the entry: where the body got to (true
position), which rule chose the step (``Decision.reason``), the winning module's b_j and pa_j (as an
absolute heading, degrees counter-clockwise from +x), the reflexes' estimate b_f of their own move,
how far the nearest exemplar of a module was (field widths, as ``bench/route_diagnosis.py`` measures it;
1 or more: no module's field contains the situation) and the best IV.B neighbours (b_m, pa_m as a
heading, widths away). The network is looked at just before it decides, so the reflex's estimate
ignores this step's fresh bump memory.

    .venv/bin/python bench/strip_entries.py --seeds 0-29 --trials 10 [--late 3] [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import sys
from multiprocessing import Pool
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np

from services.learner.config import LearnerConfig
from services.learner.core import Learner, Observation
from services.local_robot import LocalRobot, run_learning_trial
from services.simulator.world import load_world
from teseo.experiment import route_diagnosis


def heading(obs: Observation, pa: int, step_deg: float) -> int:
    return round((obs.goal_bearing_deg + pa * step_deg) % 360.0)


def what_the_network_knew(learner: Learner, obs: Observation) -> dict | None:
    net = learner.net
    if net.n_exemplars == 0:
        return None
    step_deg = learner.config.direction_step_deg
    cls = net.classify(obs.x)
    ratio = net.distances(obs.x) / net.widths()
    nearest = route_diagnosis.nearest_module_exemplar(learner, obs.x)
    neighbours = sorted(((float(net.b[m]), heading(obs, int(net.pa[m]), step_deg), float(ratio[net.owner == m].min()))
                         for m in cls.neighbours), reverse=True)
    winner = cls.winner
    return {"winner": None if winner is None else (float(net.b[winner]), heading(obs, int(net.pa[winner]), step_deg)),
            "b_f": learner._estimate_b(obs.x, obs, learner._reflex_direction(obs.x, obs)),
            "nearest": nearest["widths"] if nearest else float("nan"), "neighbours": neighbours[:4]}


def run_seed(job: tuple[int, int, int, int, dict]) -> list[tuple[int, int, list]]:
    seed, trials, max_steps, late, overrides = job
    robot = LocalRobot(load_world(route_diagnosis.WORLD), seed=seed)
    learner = Learner(LearnerConfig().with_overrides(overrides), rng=np.random.default_rng(seed))
    entries = []
    try:
        for trial in range(1, trials + 1):
            seen = {"knew": None, "steps": [], "entered": trial <= trials - late}

            def on_observe(obs, seen=seen):
                seen["knew"] = what_the_network_knew(learner, obs)

            def on_step(decision, step, seen=seen, trial=trial):
                pose = step.truth.pose
                seen["steps"].append((pose.x, pose.y, decision.reason, seen["knew"]))
                if not seen["entered"] and route_diagnosis.zone(pose.x, pose.y) == "strip":
                    seen["entered"] = True
                    entries.append((seed, trial, seen["steps"][-3:]))

            run_learning_trial(robot, learner, trial, max_steps, seed, on_step, on_observe)
    finally:
        robot.close()
    return entries


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    route_diagnosis.add_diagnosis_arguments(parser, seeds="0-29")
    args = parser.parse_args()
    with Pool(args.workers) as pool:
        for entries in pool.map(run_seed, route_diagnosis.diagnosis_jobs(args)):
            for seed, trial, steps in entries:
                print(f"seed {seed} trial {trial}")
                for x, y, reason, knew in steps:
                    if knew is None:
                        continue
                    winner = "none" if knew["winner"] is None else "b {:.1f} pa {}".format(*knew["winner"])
                    near = ", ".join(f"(b {b:.1f} pa {pa} at {w:.2f})" for b, pa, w in knew["neighbours"])
                    print(f"  to ({x:.2f}, {y:.2f}) {reason:20s} winner {winner:16s} b_f {knew['b_f']:6.1f}  "
                          f"nearest {knew['nearest']:.2f}  neighbours {near}")


if __name__ == "__main__":
    main()
