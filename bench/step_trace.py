"""Who chose each step of one trial, and why: a table of a trial, rerunnable.

Runs TESEO on ``--world`` with ``--seed`` as ``teseo suite`` does (the same cores and seeds: trials
1..``--trial`` are run, the last one is printed) and prints a line per step of trial ``--trial``:

* ``true`` and ``believed``: where the observation was taken, in the world and by dead reckoning, and
  ``drift``, the distance between them (m);
* ``goal``: the believed goal's bearing (deg, world frame);
* ``dir``: the decision's direction, goal-relative (as the learner chose it) and ``heading`` absolute;
* ``who``: the decision's source and reason (schemas.messages.DecisionReason), with ``+follower`` when the
  boundary follower chose the reflexes' direction (the reason then says why the reflexes acted);
* ``hit``: the step collided.

``--steps A-B`` keeps steps A..B (1 = the first); ``--json`` prints one JSON object a step instead. Then a
line per trial with its outcome. The trace that found where ``gen_clutter_822``'s first trial rocks at a
gap's mouth (docs/notes/2026-12-25-guard-band-tradeoff.md):

    .venv/bin/teseo worlds generate --seed 822 --kind clutter --out runs/gen_clutter_822.json
    .venv/bin/python bench/step_trace.py --world runs/gen_clutter_822.json --seed 1 --steps 28-50 \\
        --set sim.localiser=pose
"""

from __future__ import annotations

import argparse
import json
import math

from services.learner.core import Learner
from teseo.experiment.suite_runner import configs_from_settings, resolve_worlds, run_learner_seed


def _steps(text: str) -> tuple[int, int]:
    first, _, last = text.partition("-")
    try:
        a, b = int(first), int(last or first)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--steps takes A-B (1 = the first step), not {text!r}") from None
    if not 1 <= a <= b:
        raise argparse.ArgumentTypeError(f"--steps takes A-B with 1 <= A <= B, not {text!r}")
    return a, b


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", required=True, help="a bundled name or a world file")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--trial", type=int, default=1, help="the trial printed (the ones before it are run first)")
    ap.add_argument("--steps", type=_steps, default=(1, 10**9), metavar="A-B", help="only steps A..B")
    ap.add_argument("--noise-scale", type=float, default=1.0, help="the simulator's noise, scaled")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a learner setting, or sim.KEY=VALUE a simulator one (as teseo suite --set)")
    ap.add_argument("--json", action="store_true", help="one JSON object a step")
    args = ap.parse_args()
    if args.trial < 1:
        ap.error("--trial counts from 1")

    world = resolve_worlds([args.world])[0][1]
    config, sim = configs_from_settings(args.set)
    learner: list[Learner] = []
    seen: list = []  # the trial's observations, each before its decision
    where = [(world.start.x, world.start.y)]  # the true position of each observation

    def on_observe(trial: int, obs) -> None:
        if trial == args.trial:
            seen.append(obs)

    def on_step(trial: int, decision, step) -> None:
        if trial != args.trial:
            return
        k = len(seen)  # this decision was taken on observation k, at where[k - 1]
        (x, y), obs = where[k - 1], seen[-1]
        where.append((step.truth.pose.x, step.truth.pose.y))
        if not args.steps[0] <= k <= args.steps[1]:
            return
        bx, by = float(obs.odom[0]), float(obs.odom[1])
        line = {"step": k, "true": [round(x, 3), round(y, 3)], "believed": [round(bx, 3), round(by, 3)],
                "drift_m": round(math.hypot(x - bx, y - by), 3), "goal_deg": round(obs.goal_bearing_deg, 1),
                "dir_deg": round(decision.direction_deg, 1),
                "heading_deg": round((obs.goal_bearing_deg + decision.direction_deg + 180.0) % 360.0 - 180.0, 1),
                "source": decision.source, "reason": decision.reason, "follower": learner[0].follower_leads,
                "collision": bool(step.report.collision)}
        if args.json:
            print(json.dumps(line))
            return
        who = f"{line['source']}/{line['reason']}" + ("+follower" if line["follower"] else "")
        print(f"{k:4d}  true {x:6.2f} {y:6.2f}  believed {bx:6.2f} {by:6.2f}  drift {line['drift_m']:4.2f}  "
              f"goal {line['goal_deg']:7.1f}  dir {line['dir_deg']:7.1f}  heading {line['heading_deg']:7.1f}  "
              f"{who:<34s}{'  hit' if line['collision'] else ''}".rstrip())

    rows = run_learner_seed(world, args.seed, args.trial, None, args.noise_scale, config, sim, on_step=on_step,
                            on_observe=on_observe, on_learner=learner.append)
    for row in rows:
        print(f"trial {row['trial']}: reached {row['reached']}, {row['steps']} steps, {row['ratio']:.2f}x the oracle, "
              f"{row['collisions']} collisions")


if __name__ == "__main__":
    main()
