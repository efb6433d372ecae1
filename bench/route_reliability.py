"""Is a found route lost by the learning that goes on, by the noise, or never kept by the network?

For each seed, the learning run as ``teseo run`` does it; the first trial from ``--from`` on that is
within 1.15x the oracle with no collision is where the robot found a route, and the learner is copied
as it was at that trial's end. Every later trial of the run is then rerun from that copy, with the same
trial seed (the same draws of the sensor and odometry noise), each rerun starting afresh from the copy
(it learns within the trial, as any trial does, and what it learns is thrown away). The first of them
is the run's own next trial again (the same network, the same draws), which checks the rerun; from the
second on, if the reruns are good as often as the run's own trials, the learning after the route was
found neither loses it nor makes it more reliable.

``--rerun-noise-scale 0`` reruns on a body without noise instead (every rerun of a seed is then the
same trial): how often the network as found follows a route when nothing perturbs it. ``--learn-noise-scale
0`` learns on a body without noise and reruns with it: how robust a network is that never met the noise.

The trial that found the route is also replayed: each of its situations is given to a fresh copy of
the learner as it was at that trial's end, and the tool counts the steps where the network would now
move otherwise than the trial did, by the rule that chose then and the rule that would choose now
(``Decision.reason``). The copy sees the situation outside the trial's context (its bumps, loop watch
and turn round obstacles), so a reflex's choice may differ for that alone.

    .venv/bin/python bench/route_reliability.py --seeds 0-239 --trials 10 [--from 2] [--set KEY=VALUE]
        [--rerun-noise-scale 0] [--learn-noise-scale 0]
"""

from __future__ import annotations

import argparse
import copy
import statistics
import sys
from collections import Counter
from multiprocessing import Pool
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np

from services.learner.config import LearnerConfig
from services.learner.core import Learner
from services.local_robot import LocalRobot, run_learning_trial
from services.simulator.oracle import oracle_length_m
from services.simulator.world import load_world
from teseo.experiment import route_diagnosis

WORLD = route_diagnosis.WORLD
BAR = 1.15


def is_good(row: dict, oracle: float) -> bool:
    """The issue's bar for one trial: within 1.15x the oracle, with no collision."""
    return row["reached"] and row["path_length_m"] / oracle <= BAR and row["collisions"] == 0


def run_seed(job: tuple[int, int, int, int, dict, float, float]) -> dict:
    """``(seed, trials, max_steps, first, overrides, rerun_noise_scale, learn_noise_scale)`` -> the trial
    where a route was found (or None) and, for each later trial, whether the run's trial and its rerun from
    the copy were good."""
    seed, trials, max_steps, first, overrides, rerun_noise, learn_noise = job
    world = load_world(WORLD)
    oracle = oracle_length_m(world)
    robot = LocalRobot(world, seed=seed, noise_scale=learn_noise)
    rerunner = robot if rerun_noise == learn_noise else LocalRobot(world, seed=seed, noise_scale=rerun_noise)
    learner = Learner(LearnerConfig().with_overrides(overrides), rng=np.random.default_rng(seed))
    found, found_at, run, replay = None, None, [], None
    try:
        for trial in range(1, trials + 1):
            seen: list = []
            chosen: list = []
            row = run_learning_trial(robot, learner, trial, max_steps, seed, on_observe=seen.append,
                                     on_step=lambda d, _s, c=chosen: c.append(d))
            if found is not None:
                run.append(row)
            elif is_good(row, oracle) and trial >= first:
                found, found_at = copy.deepcopy(learner), trial
                replay = replayed(found, seen, chosen), row["reflex_steps"] / row["steps"]
        rerun = []
        for k, trial in enumerate(range((found_at or trials) + 1, trials + 1), start=1):
            row = run_learning_trial(rerunner, copy.deepcopy(found), trial, max_steps, seed, number=trials + k)
            rerun.append(row)
    finally:
        robot.close()
        if rerunner is not robot:
            rerunner.close()
    same = bool(run) and run[0] == rerun[0]
    return {"seed": seed, "found_at": found_at, "same_next": same, "replay": replay,
            "run": [is_good(r, oracle) for r in run[1:]], "rerun": [is_good(r, oracle) for r in rerun[1:]]}


def replayed(learner: Learner, seen: list, chosen: list) -> list[tuple[str, str, bool] | None]:
    """For each step of a trial, None if ``learner`` would now move as the trial did (within 1 deg), else
    (the rule then, the rule now, whether the same module chooses)."""
    out = []
    for observation, then in zip(seen, chosen, strict=False):
        fresh = copy.deepcopy(learner)
        fresh.start_trial("learn")
        now = fresh.observe(observation).decision
        turn = abs((now.direction_deg - then.direction_deg + 180.0) % 360.0 - 180.0)
        out.append(None if turn <= 1.0 else (then.reason, now.reason, now.module == then.module))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    route_diagnosis.add_seed_arguments(parser, seeds="0-59")
    parser.add_argument("--from", dest="first", type=int, default=2, help="the first trial that may count as found")
    parser.add_argument("--rerun-noise-scale", type=float, default=1.0,
                        help="the reruns' noise (1: the run's own draws; 0: a body without noise)")
    parser.add_argument("--learn-noise-scale", type=float, default=1.0, help="the learning run's noise")
    args = parser.parse_args()
    jobs = [(s, args.trials, args.max_steps, args.first, dict(args.set), args.rerun_noise_scale,
             args.learn_noise_scale) for s in args.seeds]
    with Pool(args.workers) as pool:
        results = pool.map(run_seed, jobs)
    found = [r for r in results if r["found_at"] is not None]
    # (trial, the run's trial good, its rerun good) for every trial from the second after a route was found
    pairs = [(r["found_at"] + k, a, b) for r in found for k, (a, b) in enumerate(zip(r["run"], r["rerun"], strict=False), 2)]
    n = len(pairs)
    print(f"{WORLD}, seeds {args.seeds[0]}..{args.seeds[-1]}, {args.trials} trials, overrides "
          f"{dict(args.set) or 'none'}, learning at noise x{args.learn_noise_scale}, reruns at noise "
          f"x{args.rerun_noise_scale}")
    print(f"seeds that found a route (a trial from trial {args.first} on within {BAR}x with no collision): "
          f"{len(found)}/{len(results)}; found in trial " + ", ".join(
              f"{t}: {sum(r['found_at'] == t for r in found)}" for t in range(args.first, args.trials + 1)))
    if not found:
        return
    replays = [r["replay"][0] for r in found]
    differ = Counter(step for steps in replays for step in steps if step is not None)
    print(f"the trials that found it: {statistics.mean(r['replay'][1] for r in found):.0%} of their steps the "
          f"reflexes'; replayed to the network at their end, {sum(differ.values())} of "
          f"{sum(len(steps) for steps in replays)} steps would move otherwise, in "
          f"{sum(any(steps) for steps in replays)} seeds; the rule then -> now: " + ", ".join(
              f"{then}->{now}{'' if same else ' (another module)'} {count}"
              for (then, now, same), count in differ.most_common()))
    if args.rerun_noise_scale == args.learn_noise_scale:
        nexts = [r for r in found if r["found_at"] < args.trials]
        print(f"the trial after it, rerun from the copy, is the run's own trial again in "
              f"{sum(r['same_next'] for r in nexts)}/{len(nexts)} seeds")
    if not n:
        return
    run_good, rerun_good = sum(a for _, a, _ in pairs), sum(b for _, _, b in pairs)
    both = sum(a and b for _, a, b in pairs)
    print(f"trials from the second after the one that found the route: {n}; within {BAR}x with no collision:")
    print(f"  the run's own trials (the learning going on):  {run_good} ({run_good / n:.0%})")
    print(f"  rerun from the network as it was when found:   {rerun_good} ({rerun_good / n:.0%})")
    print(f"  both good {both}, only the run's {run_good - both}, only the rerun's {rerun_good - both}, "
          f"neither {n - run_good - rerun_good + both}")
    rerun_seeds = [r for r in found if r["rerun"]]
    print(f"  seeds whose every rerun was good: {sum(all(r['rerun']) for r in rerun_seeds)} of the "
          f"{len(rerun_seeds)} with a rerun; whose every trial of the run was: "
          f"{sum(all(r['run']) for r in rerun_seeds)}")
    kept = [r for r in rerun_seeds if not any(r["replay"][0])]
    moved = [r for r in rerun_seeds if any(r["replay"][0])]
    print(f"  of them, where the replay moved as the trial did at every step: {sum(all(r['rerun']) for r in kept)}"
          f" of {len(kept)}; where it moved otherwise somewhere: {sum(all(r['rerun']) for r in moved)} of {len(moved)}")
    by_trial = []
    for t in range(args.first + 2, args.trials + 1):
        at = [(a, b) for u, a, b in pairs if u == t]
        by_trial.append(f"t{t} {sum(a for a, _ in at)}/{sum(b for _, b in at)}/{len(at)}")
    print("by trial (the run's good / the reruns' good / trials): " + "; ".join(by_trial))


if __name__ == "__main__":
    main()
