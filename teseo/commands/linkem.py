"""``teseo linkem``: an unreliable link emulated as a TCP proxy (:mod:`runtime.linkem`).
"""

from __future__ import annotations

import argparse
import logging
import sys

from teseo.commands.common import non_negative_float, non_negative_int, setup_logging, signal_name

log = logging.getLogger("teseo.cli")


def add_parser(sub) -> None:
    from runtime.linkem import LinkProfile

    d = LinkProfile()
    p = sub.add_parser("linkem", help="emulate an unreliable link: a TCP proxy with latency, jitter, outages",
                       description="Forward TCP connections from --listen to --target (e.g. the learner to "
                                   "the robot router's TLS port, docs/deploy.md), adding latency +- jitter "
                                   "and outages on a schedule, until SIGINT/SIGTERM or --duration. Loopback "
                                   "addresses only (any address inside a network namespace of its own).")
    p.add_argument("--listen", required=True, metavar="HOST:PORT",
                   help="where the learner connects (port 0: a free one)")
    p.add_argument("--target", required=True, metavar="HOST:PORT",
                   help="where the bytes go (the router's endpoint)")
    p.add_argument("--latency", type=non_negative_float, default=d.latency_s, metavar="S",
                   help=f"one-way delay (default {d.latency_s})")
    p.add_argument("--jitter", type=non_negative_float, default=d.jitter_s, metavar="S",
                   help=f"+- uniform on the delay, order kept (default {d.jitter_s})")
    p.add_argument("--outage-every", type=non_negative_float, default=d.outage_every_s, metavar="S",
                   help=f"period of the outages, 0 for none (default {d.outage_every_s})")
    p.add_argument("--outage", type=non_negative_float, default=d.outage_s, metavar="S",
                   help=f"length of an outage (default {d.outage_s})")
    p.add_argument("--first-outage", type=non_negative_float, default=None, metavar="S",
                   help="when the first outage starts (default: after one period)")
    p.add_argument("--mode", choices=("hold", "reset"), default=d.outage_mode,
                   help="hold: bytes wait and connections survive, as on a wifi loss; reset: connections are "
                        f"closed (default {d.outage_mode})")
    p.add_argument("--duration", type=non_negative_float, default=d.lifetime_s, metavar="S",
                   help=f"stop by itself after S seconds (default {d.lifetime_s:.0f})")
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed of the jitter (default 0)")
    p.set_defaults(func=cmd_linkem)


def cmd_linkem(args: argparse.Namespace) -> int:
    setup_logging(args.log_level, "linkem")
    import threading

    from runtime.linkem import LinkEmulator
    from runtime.service import wait_for_signal

    try:
        link = LinkEmulator(args.listen, args.target, latency_s=args.latency, jitter_s=args.jitter,
                            outage_every_s=args.outage_every or None, outage_s=args.outage,
                            first_outage_s=args.first_outage, outage_mode=args.mode, lifetime_s=args.duration,
                            seed=args.seed)
    except ValueError as exc:
        args.parser.error(str(exc))
    try:
        link.start()
    except OSError as exc:
        print(f"teseo linkem: cannot listen on {args.listen}: {exc}", file=sys.stderr)
        return 1
    over = threading.Event()
    threading.Thread(target=lambda: (link.wait_stopped(), over.set()), daemon=True).start()
    try:
        sig = wait_for_signal(over, on_ready=lambda: print(f"link emulator listening on {link.endpoint} -> "
                                                           f"{args.target}", flush=True))
    finally:
        link.stop()
    stats = link.stats
    log.info("link emulator stopped (%s): %d connections, %d outages, %d bytes up, %d down",
             signal_name(sig) if sig else "duration over", stats.connections, len(stats.outages),
             stats.bytes_up, stats.bytes_down)
    return 0
