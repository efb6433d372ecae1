"""Batches of learning runs over seeds, as ``teseo run`` would give them: what the bench scripts share.

:func:`run_seed` is one seed's trials on the local robot (the cores and seeds of ``teseo run --seed S``,
through :func:`teseo.experiment.suite_runner.run_learner_seed`, which ``teseo suite`` runs too); the
rest are the command-line options and the marks that ``bench/learning_results.py``,
``bench/sweep_learner.py``, ``bench/late_trials.py`` and ``bench/route_values.py`` have in common.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

from services.simulator.config import SimConfig
from teseo.experiment.suite_runner import learner_setting, parse_seeds, run_learner_seed, sim_setting


def run_seed(args: tuple) -> list[dict]:
    """One seed's trials: ``(world, seed, trials, max_steps, noise_scale[, LearnerConfig[, SimConfig]])``; a row
    per trial (:func:`teseo.experiment.suite_runner.run_learner_seed`, which ``teseo suite`` runs too)."""
    world_name, seed, trials, max_steps, noise, *configs = args
    config = configs[0] if configs else None
    sim = configs[1] if len(configs) > 1 else None
    return run_learner_seed(world_name, seed, trials, max_steps, noise, config, sim)


seeds_arg = parse_seeds  # "0-9", "4" or "1,3,8"


def add_run_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of a batch of learning runs (shared with bench/sweep_learner.py)."""
    parser.add_argument("--world", default="office_corridor")
    parser.add_argument("--seeds", type=seeds_arg, default=seeds_arg("0-9"))
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--max-steps", type=int, default=None,
                        help="step limit of a trial (default: 10x the oracle in steps, at least 400)")
    parser.add_argument("--noise-scale", type=float, default=1.0)
    parser.add_argument("--sim", type=_sim_setting, action="append", default=[], metavar="KEY=VALUE",
                        help="a simulator setting for every run, e.g. ir_noise=0 (services/simulator/config.py)")
    parser.add_argument("--workers", type=int, default=2)


def sim_config(args: argparse.Namespace) -> SimConfig:
    """The simulator's configuration with the ``--sim`` settings applied."""
    return SimConfig().with_overrides(dict(args.sim))


def sim_label(args: argparse.Namespace) -> str:
    """``", sim {...}"`` for a header line when ``--sim`` settings were given, else ``""``."""
    return f", sim {dict(args.sim)}" if args.sim else ""


def _argument(check: Callable[[str], tuple[str, object]]) -> Callable[[str], tuple[str, object]]:
    """A checker of teseo.experiment.suite_runner as an argparse type: its error (an unknown key, a bad value) is a usage error
    here, not a worker's."""
    def parse(text: str) -> tuple[str, object]:
        try:
            return check(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    return parse


_setting = _argument(learner_setting)
_sim_setting = _argument(sim_setting)


def add_set_argument(parser: argparse.ArgumentParser) -> None:
    """``--set KEY=VALUE`` (repeatable): a learner setting for every run (``reflex.<key>`` for the reflexes);
    ``dict(args.set)`` is then the overrides for ``LearnerConfig().with_overrides``."""
    parser.add_argument("--set", type=_setting, action="append", default=[], metavar="KEY=VALUE",
                        help="a learner setting for every run (reflex.<key> for the reflexes)")


def trial_mark(row: dict) -> str:
    """'' for a reached trial, '?' for a false arrival (believed, not true), '!' for the step limit."""
    return "" if row["reached"] else "?" if row["false_arrival"] else "!"


def never_found(rows: list[dict], good: bool) -> bool:
    """A seed that misses (not ``good``) with no trial of ``rows`` within 1.15x: a route never found (the
    others that miss found one, then lost it or collided late)."""
    return not good and min(r["ratio"] for r in rows) > 1.15
