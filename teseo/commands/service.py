"""``teseo service NAME``: one service in this process until SIGINT/SIGTERM.
"""

from __future__ import annotations

import argparse
import logging
import os

from teseo.commands.common import (
    add_service_options,
    add_zenoh_options,
    open_session,
    options_from_args,
    setup_logging,
    signal_name,
)

log = logging.getLogger("teseo.cli")


def add_parser(sub) -> None:
    p = sub.add_parser("service", help="run one service in this process until SIGINT/SIGTERM",
                       description="Run one service (simulator, sensing, safety, evaluator, learner, or "
                                   "NAME=module.path:callable) in this process until SIGINT or SIGTERM, "
                                   "then close it cleanly.")
    p.add_argument("name", metavar="NAME", help="simulator | sensing | safety | evaluator | learner "
                                                "| NAME=module.path:callable")
    add_service_options(p, robot_required=True)
    add_zenoh_options(p)
    p.set_defaults(func=cmd_service)


def cmd_service(args: argparse.Namespace) -> int:
    from services.registry import UnknownServiceError, parse_service

    try:
        name, _ = parse_service(args.name)
    except UnknownServiceError as exc:
        args.parser.error(str(exc))
    setup_logging(args.log_level, name)

    from runtime.bus import Bus
    from runtime.service import StopSignals
    from services.registry import build_service

    options = options_from_args(args)
    # A stop request during start-up (pybullet can take a while) is kept and honoured once the node is up.
    with StopSignals() as stop:
        session = open_session(args)
        if session is None:
            return 1
        with session:
            bus = Bus(session, options.robot, name)
            try:
                node = build_service(args.name, bus, options)
                node.start()
            except (UnknownServiceError, ValueError, FileNotFoundError) as exc:  # e.g. a bad world file
                bus.close()
                log.error("%s", exc)
                return 2
            except Exception:
                bus.close()
                raise
            log.info("service %s up for robot %s (pid %d)", name, options.robot, os.getpid())
            try:
                sig = stop.wait()
            finally:
                node.close()
            log.info("service %s stopped (%s)", name, signal_name(sig))
    return 0
