"""The learning curve over seeds, as ``teseo run`` would give it, with the issue's acceptance figures.

Runs TESEO (the learner core) on :class:`services.local_robot.LocalRobot` — the same cores and seeds as
``teseo run --seed S`` (``tests/test_experiment.py`` checks that a Zenoh run retraces this loop
exactly) — for several seeds in parallel, and prints per seed the path/oracle ratio of every trial,
then the figures of issue 6: goal reached everywhere, trial 1 >= 1.2x, trial 10 reached and <= 1.15x
with no collision in trials 8-10 (count of seeds), median trial 10 over seeds. A trial is reached when
the body's true final position is within the goal's tolerance (services/evaluator/outcome.py).

    .venv/bin/python bench/learning_results.py --seeds 0-9 --trials 10 [--noise-scale 2] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import statistics
from multiprocessing import Pool

from services.simulator.oracle import oracle_length_m, step_limit_for
from services.simulator.world import load_world
from teseo.analysis.suite_tables import world_summary
from teseo.experiment.seed_runs import (
    add_run_arguments,
    never_found,
    run_seed,
    sim_config,
    sim_label,
    trial_mark,
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_run_arguments(parser)
    parser.add_argument("--json", help="also write every trial's row to this file")
    args = parser.parse_args()
    jobs = [(args.world, s, args.trials, args.max_steps, args.noise_scale, None, sim_config(args)) for s in args.seeds]
    with Pool(args.workers) as pool:
        results = pool.map(run_seed, jobs)
    oracle = oracle_length_m(load_world(args.world))
    print(f"world {args.world}, oracle {oracle:.2f} m, noise x{args.noise_scale}"
          f"{sim_label(args)}, max {args.max_steps or step_limit_for(oracle)} steps")
    print("seed  " + " ".join(f"t{t:<4d}" for t in range(1, args.trials + 1)) + "  coll(8-10)")
    last = min(10, args.trials)
    good, never = 0, 0
    for rows in results:
        late = sum(r["collisions"] for r in rows if 8 <= r["trial"] <= 10)
        cells = " ".join(f"{r['ratio']:5.2f}" + trial_mark(r) for r in rows)
        print(f"{rows[0]['seed']:>4}  {cells}  {late}")
        final = rows[last - 1]
        ok = final["reached"] and final["ratio"] <= 1.15 and late == 0  # the rule for one seed
        good += ok
        never += never_found(rows[:last], ok)
    reached = sum(r["reached"] for rows in results for r in rows)
    total = sum(len(rows) for rows in results)
    first = [rows[0]["ratio"] for rows in results]
    at_last = [rows[last - 1]["ratio"] for rows in results]
    false_arrivals = sum(r["false_arrival"] for rows in results for r in rows)
    errors = [r["final_belief_error_m"] for rows in results for r in rows]
    print(f"reached {reached}/{total} trials, judged on the true final position ('!' marks a step-limit trial, "
          f"'?' a false arrival: {false_arrivals}); odometry error at the end: median {statistics.median(errors):.2f} m, "
          f"max {max(errors):.2f} m")
    print(f"trial 1: median {statistics.median(first):.2f}x, >= 1.2x in {sum(r >= 1.2 for r in first)}"
          f"/{len(first)} seeds (paper: ~13 m = 1.34x of our oracle)")
    print(f"trial {last}: median {statistics.median(at_last):.2f}x; <= 1.15x with no collision in trials 8-10 "
          f"in {good}/{len(results)} seeds (paper: ~10 m = 1.03x)")
    print(f"  of the {len(results) - good} others, {never} had no trial within 1.15x in trials 1-{last} (a route "
          f"never found) and {len(results) - good - never} had one (a route found, then lost or a late collision)")
    suite_good = world_summary([r for rows in results for r in rows[:last]])["good_seeds"]
    print(f"  by teseo suite's rule (each of trials {last - 2}-{last} within 1.15x, no collision; issue 23): "
          f"{suite_good}/{len(results)} seeds")
    within = sum(r["ratio"] <= 1.1 for rows in results for r in rows)
    print(f"trials with a path <= 1.1x the oracle ({1.1 * oracle:.2f} m, bench/deep_rl.py's default bar): "
          f"{within}/{total}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump([r for rows in results for r in rows], f, indent=1)


if __name__ == "__main__":
    main()
