"""``teseo plot DIR``: redraw the plots of a run folder (:mod:`teseo.analysis.plots`).
"""

from __future__ import annotations

import argparse

from teseo.commands.common import setup_logging


def add_parser(sub) -> None:
    p = sub.add_parser("plot", help="redraw the plots of a run folder",
                       description="Redraw map.png, learning_curve.png, map_phases.png (scenarios) and "
                                   "policy_field.png (from the run's checkpoint) in a run folder.")
    p.add_argument("run_dir", metavar="DIR", help="a folder written by teseo run")
    p.add_argument("--no-policy", action="store_true", help="skip the policy field")
    p.set_defaults(func=cmd_plot)


def cmd_plot(args: argparse.Namespace) -> int:
    setup_logging(args.log_level, "plot")
    from teseo.analysis.plots import main as plot_main

    return plot_main([args.run_dir, *(["--no-policy"] if args.no_policy else [])])
