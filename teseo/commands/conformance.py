"""``teseo conformance``: check a running body against the contract (:mod:`teseo.tools.body_conformance`).
"""

from __future__ import annotations

import argparse

from teseo.commands.common import add_zenoh_options, non_negative_float, open_session, robot_id, setup_logging


def add_parser(sub) -> None:
    p = sub.add_parser("conformance", help="check a running body (simulator or hardware bridge) against the "
                                           "contract of docs/hardware-bridge.md",
                       description="Talk to the body of robot ID alone (no safety service may run: the suite "
                                   "plays safety, with safety's own emergency routine) and check info, reset, "
                                   "a commanded step's sub-step handshake and message order, stop_retract, a "
                                   "replayed reset, stale commands, a stale and a missed verdict, the resend, "
                                   "ranges and bumpers beside a wall, the path per step. Prints a pass/fail "
                                   "table; exit 0 when no check failed, 1 otherwise.")
    p.add_argument("--robot", type=robot_id, required=True, help="the robot id of the body under test")
    p.add_argument("--body", default="simulator", metavar="NAME",
                   help="the body's service name: alive/NAME, status/NAME (default simulator)")
    p.add_argument("--motion-timeout", type=non_negative_float, default=20.0, metavar="S",
                   help="longest wait for one motion, the body's own verdict timeout included (default 20)")
    p.add_argument("--reply-timeout", type=non_negative_float, default=10.0, metavar="S",
                   help="longest wait for a query's answer or the scan after a reset (default 10)")
    p.add_argument("--turret-tolerance", type=non_negative_float, default=5.0, metavar="DEG",
                   help="how far the turret may be from the goal's bearing (default 5)")
    p.add_argument("--world", default="", metavar="FILE",
                   help="the body's map for the checks beside a wall (default: the world body/info names)")
    p.add_argument("--skip", nargs="+", default=[], choices=("ranges", "contact"), metavar="CHECK",
                   help="checks a body cannot meet, printed as not checked: ranges (needs a reset to a pose "
                        "beside a wall of the map), contact (also drives into that wall); a real robot skips both")
    add_zenoh_options(p)
    p.set_defaults(func=cmd_conformance)


def cmd_conformance(args: argparse.Namespace) -> int:
    setup_logging(args.log_level, "conformance")

    from runtime.bus import Bus
    from teseo.tools.body_conformance import ConformanceConfig, Suite, table

    session = open_session(args)
    if session is None:
        return 1
    with session:
        bus = Bus(session, args.robot, "conformance")
        try:
            checks = Suite(bus, ConformanceConfig(body_service=args.body, motion_timeout_s=args.motion_timeout,
                                                  reply_timeout_s=args.reply_timeout,
                                                  turret_tol_deg=args.turret_tolerance, world=args.world,
                                                  skip=frozenset(args.skip))).run()
        finally:
            bus.close()
    print(table(checks), flush=True)
    return 0 if checks and all(c.ok for c in checks) else 1
