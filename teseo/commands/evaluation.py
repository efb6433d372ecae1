"""``teseo eval``: the greedy policy of a checkpoint from random starts (:mod:`teseo.experiment.greedy_eval`).
"""

from __future__ import annotations

import argparse
import json
import sys

from services.options import ServiceOptions
from teseo.analysis.run_folder import _jsonable
from teseo.commands.common import (
    key_value,
    non_negative_float,
    non_negative_int,
    positive_int,
    robot_id,
    setup_logging,
)


def add_parser(sub) -> None:
    p = sub.add_parser("eval", help="the greedy policy of a checkpoint from random starts: success, SPL",
                       description="Run the greedy policy of a learner checkpoint from N random collision-free "
                                   "starts in the office (the start's room) and report the success rate, SPL "
                                   "(Anderson et al. 2018) and the path/oracle ratio; prints a table (JSON with "
                                   "--json) and writes eval.json.")
    p.add_argument("--checkpoint", required=True, metavar="C",
                   help="a learner checkpoint: a run folder, its checkpoint/ folder or a learner.ckpt file")
    p.add_argument("--starts", type=positive_int, default=20, metavar="N", help="episodes (default 20)")
    p.add_argument("--world", default="office_corridor", help="bundled world name or path (default office_corridor)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed of the starts and the noise (default 0)")
    p.add_argument("--max-steps", type=positive_int, default=400, help="step limit of an episode (default 400)")
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default: a new runs/eval-... folder)")
    p.add_argument("--inproc", action="store_true", help="every service in this process on one Zenoh session")
    p.add_argument("--robot", type=robot_id, default=ServiceOptions().robot, help="robot id (default r1)")
    p.add_argument("--noise-scale", type=non_negative_float, default=1.0, help="sensor noise factor (default 1)")
    p.add_argument("--extra", type=key_value, action="append", default=[], metavar="KEY=VALUE",
                   help="a service constant, e.g. sensing.goal_scale_m=5 (repeatable; docs/running.md)")
    p.add_argument("--no-plots", action="store_true", help="do not draw eval_starts.png")
    p.add_argument("--json", action="store_true", help="print the summary as JSON instead of a table")
    p.set_defaults(func=cmd_eval)


def cmd_eval(args: argparse.Namespace) -> int:
    setup_logging(args.log_level, "eval")
    return run_eval(args)


def run_eval(args: argparse.Namespace) -> int:
    """``teseo eval``: prints eval.json's summary (a table, JSON with ``--json``); 0 if every episode ran to its
    end, 1 otherwise."""
    from services.options import ServiceOptions
    from services.registry import UnknownServiceError
    from teseo.analysis.run_folder import RunFolderExists
    from teseo.experiment.greedy_eval import evaluate
    from teseo.experiment.runner import RunError

    try:
        options = ServiceOptions(robot=getattr(args, "robot", "r1"), noise_scale=getattr(args, "noise_scale", 1.0),
                                 extra=dict(getattr(args, "extra", [])))
        report = evaluate(args.checkpoint, starts=args.starts, world=args.world, seed=args.seed,
                          max_steps=args.max_steps, inproc=args.inproc, out=args.out, options=options,
                          plots=not getattr(args, "no_plots", False))
    except (RunFolderExists, ValueError, FileNotFoundError, UnknownServiceError) as exc:
        print(f"teseo eval: {exc}", file=sys.stderr)
        return 2
    except (RunError, TimeoutError) as exc:
        print(f"teseo eval: {exc}", file=sys.stderr)
        return 1
    summary = _jsonable({k: v for k, v in report.items() if k != "episodes"})
    if getattr(args, "json", False):
        print(json.dumps(summary, indent=1))
    else:
        from teseo.analysis.tables import key_values

        print(key_values(summary))
    return 1 if any(e["reason"] == "aborted" for e in report["episodes"]) else 0
