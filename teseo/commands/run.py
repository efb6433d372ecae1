"""``teseo run``: the main job; bring up a robot's services and run the experiment (:mod:`teseo.experiment.plan`).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from typing import TYPE_CHECKING

from services.registry import SERVICE_NAMES
from teseo.commands.common import (
    add_service_options,
    non_negative_float,
    options_from_args,
    port,
    positive_int,
    services,
    setup_logging,
)
from teseo.tools.foxglove_live import add_live_options

if TYPE_CHECKING:
    from teseo.experiment.plan import ExperimentConfig


def _phases(value: str) -> tuple[int, int, int]:
    """``3,3,3`` -> ``(3, 3, 3)``: the trials of a scenario's three phases."""
    parts = [p.strip() for p in value.split(",")]
    if len(parts) != 3 or not all(p.isdigit() for p in parts) or not sum(map(int, parts)):
        raise argparse.ArgumentTypeError(f"{value!r} is not three trial counts N,M,K (integers >= 0, not all 0)")
    return tuple(int(p) for p in parts)


def add_parser(sub) -> None:
    from services.registry import SERVICE_NAMES

    p = sub.add_parser("run", help="the main job: bring up a robot's services and run the experiment",
                       description="Start every service (each its own OS process around an embedded "
                                   "Zenoh router, or all on one session with --inproc) and run the trials.")
    add_service_options(p, robot_required=False)
    p.add_argument("--trials", type=positive_int, default=15,
                   help="number of trials (with --scenario: of the first phase) (default 15)")
    p.add_argument("--max-steps", type=positive_int, default=None,
                   help="step limit of one trial (default: 10x the world's oracle in steps, at least 400)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="where trials.jsonl, steps.jsonl, trajectories, checkpoint and plots go; must not hold a "
                        "run already (default: a new runs/<time>-<world>-s<seed> folder)")
    p.add_argument("--inproc", action="store_true",
                   help="run every service in this process on one shared Zenoh session")
    p.add_argument("--scenario", choices=("none", "obstacle", "goal-change"), default="none",
                   help="obstacle: learn, then an obstacle on the route, then without; goal-change: goal A, "
                        "goal B, goal A again (paper section VII) (default none)")
    p.add_argument("--phases", type=_phases, default=None, metavar="N,M,K",
                   help="trials of the scenario's three phases (default: --trials, then 3,3 for obstacle, "
                        "5,3 for goal-change)")
    p.add_argument("--stall-timeout", type=non_negative_float, default=30.0, metavar="S",
                   help="abort a trial when nothing progresses for S seconds (default 30)")
    p.add_argument("--no-plots", action="store_true", help="do not draw the plots at the end")
    p.add_argument("--record", action="store_true",
                   help="record every message on teseo/<robot>/** into DIR/recording.mcap (docs/recording.md)")
    p.add_argument("--record-json", action="store_true",
                   help="--record, plus a JSON copy of every message for Foxglove (json/<key> channels)")
    add_live_options(p)
    p.add_argument("--config", default="local", metavar="PROFILE", help="Zenoh profile (default local)")
    p.add_argument("--port", type=port, default=None,
                   help="port of the embedded router on 127.0.0.1 (default: a free one)")
    p.add_argument("--services", type=services, default=SERVICE_NAMES,
                   metavar="A,B,...", help=f"services to start (default {','.join(SERVICE_NAMES)})")
    p.add_argument("--no-respawn", dest="respawn", action="store_false",
                   help="do not restart a service process that dies")
    p.add_argument("--alive-timeout", type=non_negative_float, default=60.0, metavar="S",
                   help="how long to wait for every service to come up (default 60 s)")
    p.add_argument("--config-file", default=None, metavar="FILE",
                   help="flags from a TOML file (keys: the flags' names, [extra] a table) or a run folder's "
                        "config.json (repeats that run); flags given here win (teseo/experiment/runfile.py)")
    p.set_defaults(func=cmd_run)


def cmd_run(args: argparse.Namespace) -> int:
    setup_logging(args.log_level, "run")
    try:
        import teseo.experiment.plan  # noqa: F401 -- the trials; a build without them only brings up
    except ModuleNotFoundError as exc:
        if exc.name != "teseo.experiment.plan":
            raise
        return bring_up_and_stop(args)
    return int(run_experiment(args) or 0)


def bring_up_and_stop(args: argparse.Namespace) -> int:
    """Start the System, wait until every service is alive, say who is up, stop everything."""
    from services.registry import UnknownServiceError
    from teseo.experiment.launch import System

    options = options_from_args(args)
    try:
        system = System(options, inproc=args.inproc, services=args.services, port=args.port,
                        respawn=args.respawn, config=args.config)
    except UnknownServiceError as exc:
        args.parser.error(str(exc))
    try:
        with system:
            system.wait_alive(args.alive_timeout)
            print(system.describe(), flush=True)
    except (TimeoutError, UnknownServiceError) as exc:
        print(f"teseo run: {exc}", file=sys.stderr)
        return 1
    print("stopped", flush=True)
    return 0


def config_from_args(args: argparse.Namespace) -> ExperimentConfig:
    """An ExperimentConfig from ``teseo run``'s arguments (attributes it lacks keep their defaults)."""
    from teseo.experiment.plan import ExperimentConfig

    defaults = ExperimentConfig()

    def get(name: str, default):
        value = getattr(args, name, None)
        return default if value is None else value

    phases = get("phases", None)
    if isinstance(phases, str):
        phases = tuple(int(p) for p in phases.split(",") if p.strip())
    runner = dataclasses.replace(defaults.runner, stall_timeout_s=get("stall_timeout", defaults.runner.stall_timeout_s))
    out = get("out", None)
    return ExperimentConfig(
        options=options_from_args(args), trials=get("trials", defaults.trials),
        max_steps=get("max_steps", defaults.max_steps), out=out, inproc=bool(get("inproc", False)),
        scenario=get("scenario", "none"), phases=phases, mode=get("mode", "learn"),
        plots=not get("no_plots", False), profile=get("config", "local"), port=get("port", None),
        services=tuple(get("services", SERVICE_NAMES)), respawn=get("respawn", True),
        alive_timeout_s=get("alive_timeout", defaults.alive_timeout_s), runner=runner,
        record=bool(get("record", False) or get("record_json", False)), record_json=bool(get("record_json", False)),
        foxglove_port=get("foxglove", None), foxglove_host=get("foxglove_host", defaults.foxglove_host))


def run_experiment(args: argparse.Namespace) -> int:
    """``teseo run``: 0 when every trial ran to its end (goal or step limit), 1 otherwise."""
    from services.registry import UnknownServiceError
    from teseo.analysis.run_folder import RunFolderExists
    from teseo.experiment.plan import run as run_plan
    from teseo.experiment.runner import RunError

    try:
        config = config_from_args(args)
        result = run_plan(config)
    except (RunFolderExists, ValueError, FileNotFoundError, UnknownServiceError) as exc:
        print(f"teseo run: {exc}", file=sys.stderr)
        return 2
    except (RunError, TimeoutError) as exc:
        print(f"teseo run: {exc}", file=sys.stderr)
        return 1
    return 1 if result.aborted else 0
