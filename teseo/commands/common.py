"""The pieces several commands share: argument types, the service options, the Zenoh options and session, logging.
"""

from __future__ import annotations

import argparse
import json
import logging
import re
import signal
import sys

from services.options import ServiceOptions

log = logging.getLogger("teseo.cli")


STEPPING = ("lockstep", "realtime")
LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR")
CONTROLLERS = ("teseo", "reflexes", "apf", "vfh")
ROBOT_ID = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_\-]{0,31}$")  # schemas.base.ROBOT_ID_PATTERN (a test checks)


# -- argument types ------------------------------------------------------------------
def robot_id(value: str) -> str:
    if not ROBOT_ID.match(value):
        raise argparse.ArgumentTypeError(f"{value!r} is not a robot id (1-32 of A-Z a-z 0-9 _ -, not starting with -)")
    return value


def parse_number(value: str, kind: type, noun: str):
    """``kind(value)``, or the error argparse prints as ``argument --seed: 'abc' is not an integer``."""
    try:
        return kind(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{value!r} is not {noun}") from None


def non_negative_int(value: str) -> int:
    number = parse_number(value, int, "an integer")
    if number < 0:
        raise argparse.ArgumentTypeError(f"{value} is negative")
    return number


def positive_int(value: str) -> int:
    number = parse_number(value, int, "an integer")
    if number < 1:
        raise argparse.ArgumentTypeError(f"{value} is not a positive integer")
    return number


def non_negative_float(value: str) -> float:
    number = parse_number(value, float, "a number")
    if not number >= 0.0 or number == float("inf"):  # also rejects nan
        raise argparse.ArgumentTypeError(f"{value} is not a finite number >= 0")
    return number


def services(value: str) -> tuple[str, ...]:
    """``simulator,sensing`` -> the service specs, each a known name or NAME=module.path:callable."""
    from services.registry import UnknownServiceError, parse_service

    specs = tuple(x.strip() for x in value.split(",") if x.strip())
    if not specs:
        raise argparse.ArgumentTypeError("no service named")
    try:
        for spec in specs:
            parse_service(spec)
    except UnknownServiceError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return specs


def key_value(value: str) -> tuple[str, str]:
    key, sep, val = value.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"{value!r} is not KEY=VALUE")
    return key, val


def port(value: str) -> int:
    number = parse_number(value, int, "an integer")
    if not 0 <= number <= 65535:
        raise argparse.ArgumentTypeError(f"{value} is not a TCP port (0 picks a free one)")
    return number


# -- service options: one set of flags for `service` and `run` ---------------------------
def add_service_options(parser: argparse.ArgumentParser, *, robot_required: bool) -> None:
    """The flags that become a :class:`ServiceOptions` (see :func:`options_from_args`)."""
    group = parser.add_argument_group("service options")
    defaults = ServiceOptions()
    group.add_argument("--robot", type=robot_id, required=robot_required,
                       default=None if robot_required else defaults.robot,
                       help="robot id; namespaces every key as teseo/<robot>/..."
                            + ("" if robot_required else f" (default {defaults.robot})"))
    group.add_argument("--world", default=defaults.world,
                       help=f"bundled world name or path to a world JSON file (default {defaults.world})")
    group.add_argument("--seed", type=non_negative_int, default=defaults.seed,
                       help=f"seed of every random generator (default {defaults.seed})")
    group.add_argument("--stepping", choices=STEPPING, default=defaults.stepping,
                       help="lockstep: the body waits for each safety verdict (reproducible); "
                            "realtime: sub-steps paced at ~0.5 m/s, verdicts applied when they arrive "
                            f"(default {defaults.stepping})")
    group.add_argument("--gui", action="store_true", help="show the pybullet GUI (simulator)")
    group.add_argument("--noise-scale", type=non_negative_float, default=defaults.noise_scale,
                       help="multiplies every sensor and odometry noise level of the simulator "
                            f"(default {defaults.noise_scale})")
    group.add_argument("--controller", choices=CONTROLLERS, default=defaults.controller,
                       help="who acts as the learner: TESEO or a baseline controller "
                            f"(default {defaults.controller})")
    group.add_argument("--checkpoint-dir", default=defaults.checkpoint_dir,
                       help="learner: write checkpoints here (default: none)")
    group.add_argument("--resume", action="store_true",
                       help="learner: continue from the last checkpoint in --checkpoint-dir")
    group.add_argument("--extra", type=key_value, action="append", default=[], metavar="KEY=VALUE",
                       help="a service constant, e.g. learner.borrow_margin=0 or sim.turret_max_rate_dps=30 "
                            "(repeatable; docs/running.md)")
    group.add_argument("--beacon", type=non_negative_float, default=None, metavar="R",
                       help="the goal is a light beacon the body senses within R m in line of sight (paper VIII; "
                            "default: on, 5 m, or the world's own range); --beacon 0: none, whatever the world "
                            "says (the paper's first experiments); same as --extra sim.beacon_range_m=R")


def options_from_args(args: argparse.Namespace) -> ServiceOptions:
    extra = dict(args.extra)
    if args.beacon is not None:
        extra["sim.beacon_range_m"] = repr(float(args.beacon))
    return ServiceOptions(robot=args.robot, world=args.world, seed=args.seed, stepping=args.stepping,
                          gui=args.gui, noise_scale=args.noise_scale, controller=args.controller,
                          checkpoint_dir=args.checkpoint_dir, resume=args.resume, extra=extra)


def add_zenoh_options(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("zenoh")
    group.add_argument("--config", default="local", metavar="PROFILE",
                       help="Zenoh profile: a name in deploy/ (local -> deploy/local.json5) or a path "
                            "(default local)")
    group.add_argument("--connect", action="extend", nargs="+", metavar="EP", default=None,
                       help="endpoints to connect to, e.g. tcp/127.0.0.1:7447 (replace the profile's)")
    group.add_argument("--listen", action="extend", nargs="+", metavar="EP", default=None,
                       help="endpoints to listen on (replace the profile's; implies peer mode "
                            "unless --mode is given)")
    group.add_argument("--mode", choices=("client", "peer", "router"), default=None,
                       help="Zenoh mode (default: the profile's)")


def open_session(args: argparse.Namespace):
    """The Zenoh session of a command's ``--config/--mode/--listen/--connect``: a bad profile is a usage
    error; a session that cannot open is logged and gives None (the command exits 1)."""
    import zenoh

    from runtime.session import load_config

    mode = args.mode or ("peer" if args.listen and not args.connect else None)
    try:
        config = load_config(args.config, mode=mode, listen=args.listen, connect=args.connect)
    except FileNotFoundError as exc:
        args.parser.error(str(exc))
    try:
        return zenoh.open(config)
    except zenoh.ZError as exc:
        log.error("cannot open the Zenoh session (profile %s): %s", args.config, exc)
        return None


def setup_logging(level: str, who: str) -> None:
    logging.basicConfig(stream=sys.stderr, level=getattr(logging, level),
                        format=f"%(asctime)s %(levelname)-7s [{who}] %(name)s: %(message)s", force=True)


def simulator_cli(function: str, *args, as_table: bool = False) -> int:
    import importlib

    try:
        simulator_cli = importlib.import_module("services.simulator.listing")
    except ModuleNotFoundError as exc:
        print(f"teseo: the simulator's command line is not available ({exc})", file=sys.stderr)
        return 2
    try:
        result = getattr(simulator_cli, function)(*args)
    except (ValueError, FileNotFoundError) as exc:  # a bad world file or argument: say which, no traceback
        print(f"teseo: {exc}", file=sys.stderr)
        return 2
    if isinstance(result, int) and not isinstance(result, bool):
        return result
    if isinstance(result, dict) and as_table:
        from teseo.analysis.tables import key_values

        print(key_values(result))
    elif result is not None:
        print(json.dumps(result, indent=2, default=str))
    return 0


def signal_name(sig: int) -> str:
    return signal.Signals(sig).name if sig else "stop requested"
