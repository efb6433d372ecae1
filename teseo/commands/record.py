"""``teseo record``: every message on teseo/** into an MCAP file (:mod:`teseo.tools.recorder`).
"""

from __future__ import annotations

import argparse
import sys

from teseo.commands.common import add_zenoh_options, non_negative_float, open_session, robot_id, setup_logging
from teseo.tools.foxglove_live import add_live_options


def add_parser(sub) -> None:
    p = sub.add_parser("record", help="record every message on teseo/** into an MCAP file",
                       description="Subscribe to teseo/** (or teseo/<robot>/**) beside a running system and write "
                                   "every message, as sent (msgpack), into one MCAP file: one channel per key "
                                   "expression, the JSON Schema of its model, receive time as log time, the "
                                   "sender's stamp as publish time. Runs until SIGINT/SIGTERM or --duration; "
                                   "answers the status query teseo/<robot>/status/recorder meanwhile.")
    p.add_argument("--robot", type=robot_id, default=None, help="record only teseo/<robot>/** (default: every robot)")
    p.add_argument("--out", default=None, metavar="FILE",
                   help="the MCAP file (default runs/<time>-record[-<robot>].mcap); an existing file is refused")
    p.add_argument("--duration", type=non_negative_float, default=None, metavar="S",
                   help="stop after S seconds (default: at SIGINT/SIGTERM)")
    p.add_argument("--json", action="store_true",
                   help="also write a JSON copy of every message (channels json/<key>, message encoding json), "
                        "which Foxglove can decode")
    add_live_options(p)
    p.add_argument("--world", default=None, metavar="W",
                   help="the world the robots run in (bundled name or file), drawn on the Foxglove channels")
    add_zenoh_options(p)
    p.set_defaults(func=cmd_record)


def cmd_record(args: argparse.Namespace) -> int:
    setup_logging(args.log_level, "record")
    import time
    from pathlib import Path

    from runtime.service import StopSignals
    from teseo.tools.recorder import Recorder

    out = Path(args.out) if args.out else \
        Path("runs") / f"{time.strftime('%Y%m%d-%H%M%S')}-record{'-' + args.robot if args.robot else ''}.mcap"
    if out.exists():
        args.parser.error(f"{out} exists; a recording is never overwritten")
    world = None
    if args.world is not None:
        from services.simulator.world import WorldError, load_world

        try:
            world = load_world(args.world)
        except (WorldError, FileNotFoundError) as exc:
            args.parser.error(str(exc))
    with StopSignals() as stop:
        session = open_session(args)
        if session is None:
            return 1
        live = None
        if args.foxglove is not None:
            from teseo.tools.foxglove_live import LiveServer

            try:
                live = LiveServer(args.foxglove, args.foxglove_host)
            except ValueError as exc:  # LiveServerError: the port is taken
                session.close()
                args.parser.error(str(exc))
        with session, Recorder(session, out, robot=args.robot, json_copies=args.json, serve_status=True,
                               metadata={"command": " ".join(sys.argv)}, live=live,
                               world_for_trial=lambda trial: world) as recorder:
            print(f"recording {recorder.key_expr} to {out}", flush=True)
            if live is not None:
                print(f"Foxglove: connect to {live.url}", flush=True)
            if args.duration is not None:
                stop.event.wait(args.duration)
            else:
                stop.wait()
    print(f"{recorder.messages} messages on {len(recorder.counts)} keys in {out}", flush=True)
    for key, count in sorted(recorder.counts.items()):
        print(f"  {count:>7}  {key}", flush=True)
    return 0
