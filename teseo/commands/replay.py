"""``teseo replay FILE``: republish a recording with its original spacing (:mod:`teseo.tools.playback`).
"""

from __future__ import annotations

import argparse
import sys

from teseo.commands.common import add_zenoh_options, non_negative_float, open_session, robot_id, setup_logging


def add_parser(sub) -> None:
    p = sub.add_parser("replay", help="republish a recording with its original spacing",
                       description="Republish the msgpack messages of an MCAP recording in the senders' order "
                                   "with the original spacing, so that one service started alone can be fed a real run "
                                   "(docs/recording.md).")
    p.add_argument("file", metavar="FILE", help="an MCAP file written by teseo record or teseo run --record")
    p.add_argument("--topics", nargs="+", default=None, metavar="TOPIC",
                   help="only these topics: names after teseo/<robot>/ (trial body/scan), globs (body/*) or keys "
                        "(default: every topic)")
    p.add_argument("--speed", type=non_negative_float, default=1.0, metavar="X",
                   help="X times the recorded pace; 0: as fast as possible (default 1)")
    p.add_argument("--robot", type=robot_id, default=None,
                   help="republish as this robot (keys and header.robot rewritten; default: as recorded)")
    p.add_argument("--source-robot", type=robot_id, default=None,
                   help="replay only this recorded robot (needed with --robot when the file holds several)")
    p.add_argument("--order", choices=("publish", "log"), default="publish",
                   help="publish: in the senders' stamp order, the causal order when they shared one host; "
                        "log: in the order the recorder received them (senders on several hosts) (default publish)")
    p.add_argument("--wait-for", nargs="+", default=[], metavar="SERVICE",
                   help="first wait until these services' liveliness tokens are up (e.g. sensing)")
    p.add_argument("--wait-timeout", type=non_negative_float, default=30.0, metavar="S",
                   help="how long --wait-for waits (default 30 s)")
    add_zenoh_options(p)
    p.set_defaults(func=cmd_replay)


def cmd_replay(args: argparse.Namespace) -> int:
    setup_logging(args.log_level, "replay")
    from pathlib import Path

    from teseo.tools.playback import replay, robots_in, wait_for_services

    if not Path(args.file).is_file():
        args.parser.error(f"{args.file} is not a file")
    try:
        recorded = robots_in(args.file)
    except (FileNotFoundError, ValueError) as exc:
        args.parser.error(str(exc))
    session = open_session(args)
    if session is None:
        return 1
    with session:
        if args.wait_for:
            robot = args.robot or args.source_robot or (recorded[0] if len(recorded) == 1 else None)
            if robot is None:
                args.parser.error("--wait-for needs --robot when the recording holds several robots")
            missing = wait_for_services(session, robot, args.wait_for, args.wait_timeout)
            if missing:
                print(f"teseo replay: not alive after {args.wait_timeout:g} s: {', '.join(missing)}",
                      file=sys.stderr)
                return 1
        try:
            stats = replay(session, args.file, topics=args.topics, speed=args.speed, robot=args.robot,
                           source_robot=args.source_robot, order=args.order)
        except ValueError as exc:
            args.parser.error(str(exc))
    print(f"replayed {stats.messages} messages ({stats.span_s:.1f} s recorded)", flush=True)
    for name, count in sorted(stats.published.items()):
        print(f"  {count:>7}  {name}", flush=True)
    return 0
