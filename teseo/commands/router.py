"""``teseo router``: the embedded Zenoh router alone (the robot's router in a two-host deployment).
"""

from __future__ import annotations

import argparse
import json
import logging

from teseo.commands.common import port, setup_logging, signal_name

log = logging.getLogger("teseo.cli")


def add_parser(sub) -> None:
    p = sub.add_parser("router", help="run the embedded Zenoh router alone",
                       description="Run the Zenoh router that `teseo run` embeds, so that services "
                                   "started one by one with `teseo service` find each other. Prints the "
                                   "endpoints it listens on, then runs until SIGINT/SIGTERM.")
    p.add_argument("--config", default="local", metavar="PROFILE",
                   help="profile; its router variant <PROFILE>-router is used when it exists (default local)")
    p.add_argument("--port", type=port, default=None,
                   help="listen on tcp/127.0.0.1:PORT instead of the profile's endpoints (0: a free port)")
    p.add_argument("--listen", action="extend", nargs="+", metavar="EP", default=None,
                   help="endpoints to listen on (replace the profile's)")
    p.set_defaults(func=cmd_router)


def cmd_router(args: argparse.Namespace) -> int:
    setup_logging(args.log_level, "router")
    import zenoh

    from runtime.service import wait_for_signal
    from runtime.session import free_port, load_config, loopback_endpoint
    from teseo.experiment.launch import router_profile

    listen = args.listen
    if args.port is not None:
        listen = [*(listen or []), loopback_endpoint(args.port or free_port())]
    try:
        config = load_config(router_profile(args.config), mode="router", listen=listen)
    except FileNotFoundError as exc:
        args.parser.error(str(exc))
    endpoints = json.loads(config.get_json("listen/endpoints"))
    with zenoh.open(config):
        sig = wait_for_signal(on_ready=lambda: print(f"router listening on {' '.join(endpoints)}",
                                                     flush=True))
    log.info("router stopped (%s)", signal_name(sig))
    return 0
