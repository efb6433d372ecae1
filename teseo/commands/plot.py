"""``teseo plot DIR``: redraw the plots of a run folder (:mod:`teseo.analysis.plots`), or draw a suite
folder's figures (:mod:`teseo.analysis.suite_figures`).
"""

from __future__ import annotations

import argparse

from teseo.commands.common import setup_logging


def add_parser(sub) -> None:
    p = sub.add_parser("plot", help="redraw the plots of a run folder, or draw a suite folder's figures",
                       description="Redraw map.png, learning_curve.png, map_phases.png (scenarios) and "
                                   "policy_field.png (from the run's checkpoint) in a run folder; in a folder of "
                                   "teseo suite, draw figures/<world>.png: the learning curve over seeds (median, "
                                   "25-75%) beside the map with the median seed's last trial.")
    p.add_argument("run_dir", metavar="DIR", help="a folder written by teseo run or teseo suite")
    p.add_argument("--no-policy", action="store_true", help="skip the policy field (a run folder)")
    p.add_argument("--no-trajectories", action="store_true",
                   help="a suite folder: do not drive the median seed again for its last trajectory")
    p.set_defaults(func=cmd_plot)


def cmd_plot(args: argparse.Namespace) -> int:
    setup_logging(args.log_level, "plot")
    from teseo.analysis.plots import main as plot_main
    from teseo.analysis.suite_figures import is_suite_dir, plot_suite

    if is_suite_dir(args.run_dir):
        from teseo.experiment.suite_runner import last_trajectory

        for path in plot_suite(args.run_dir, None if args.no_trajectories else last_trajectory):
            print(path, flush=True)
        return 0
    return plot_main([args.run_dir, *(["--no-policy"] if args.no_policy else [])])
