"""The ``teseo`` command.

    teseo service NAME --robot ID [--config PROFILE] [--connect EP ...] [--listen EP ...] [options]
    teseo router [--config PROFILE] [--port P]
    teseo run [--world W] [--trials N] [--seed S] [--out DIR] [--inproc] [--controller C] [--scenario S] ...
    teseo eval --checkpoint C [--starts N] [--world W] [--seed S] [--inproc]
    teseo plot DIR
    teseo record [--robot ID] [--config PROFILE] [--connect EP ...] [--out FILE] [--duration S] [--json]
    teseo replay FILE [--topics T ...] [--speed X] [--robot ID] [--wait-for SERVICE ...]
    teseo worlds [--json] | teseo worlds generate --seed N [--kind K] [--count K] --out FILE|DIR
    teseo oracle --world W
    teseo suite --world W [--world W2 ...] --seeds A-B --trials N --out DIR [--workers K] [--dask ADDRESS] ...
    teseo compare A B [--world W ...] [--boot N]
    teseo linkem --listen HOST:PORT --target HOST:PORT [--latency S] [--jitter S] [--outage-every S] ...
    teseo conformance --robot ID [--config PROFILE] [--connect EP ...] [--body NAME]

This module is only the parser and the dispatch. Every subcommand is one module of
:mod:`teseo.commands` whose ``add_parser(subparsers)`` declares its flags and sets ``func``;
heavy modules (zenoh, the services) are imported inside the commands, so ``--help`` works
without any service installed.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Sequence

from teseo.commands import (
    compare,
    conformance,
    evaluation,
    export,
    linkem,
    oracle,
    plot,
    record,
    replay,
    router,
    run,
    service,
    suite,
    worlds,
)
from teseo.commands.common import LOG_LEVELS

log = logging.getLogger("teseo.cli")

#: The subcommands, in the order ``teseo --help`` lists them.
COMMANDS = (service, router, run, evaluation, plot, worlds, oracle, record, replay, linkem, conformance, suite, compare,
            export)


def _version() -> str:
    """The installed distribution's version (a checkout that was never installed has none)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("teseo")
    except PackageNotFoundError:
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="teseo", description="TESEO, a reinforcement-learning navigator, "
                                                              "as Zenoh services on a simulated Nomad 200.")
    parser.add_argument("--version", action="version", version=f"teseo {_version()}")
    parser.add_argument("--log-level", default="INFO", choices=LOG_LEVELS,
                        help="log level on stderr (default INFO)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for command in COMMANDS:
        command.add_parser(sub)
    for subparser in sub.choices.values():
        subparser.set_defaults(parser=subparser)
        # `teseo run --log-level DEBUG` as well as `teseo --log-level DEBUG run`; SUPPRESS keeps the latter's
        # value when the subcommand's flag is not given.
        subparser.add_argument("--log-level", default=argparse.SUPPRESS, choices=LOG_LEVELS,
                               help="log level on stderr (default INFO)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    # The plots are files: no window, whatever the display. Set here, not on importing teseo.analysis.plots, so that
    # a notebook keeps its own backend; an MPLBACKEND the user set wins.
    os.environ.setdefault("MPLBACKEND", "Agg")
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    if getattr(args, "config_file", None):
        args = parser.parse_args(_with_config_file(args, argv))
    from runtime.service import sigterm_as_keyboard_interrupt

    sigterm_as_keyboard_interrupt()  # SIGTERM unwinds like Ctrl-C: every `with` closes what it opened
    try:
        code = args.func(args)
        sys.stdout.flush()  # a reader that went away is found here, in the handler below, not at exit
        return code
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader went away (`teseo compare A B | head`): no traceback; stdout is pointed at devnull so that
        # the interpreter's own flush at exit does not fail again (Python docs, "Note on SIGPIPE")
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


def _with_config_file(args: argparse.Namespace, argv: list[str]) -> list[str]:
    """``argv`` with the flags of ``--config-file`` right after the subcommand, so that the command line's
    own flags, which come later, win; a bad file is a usage error (exit 2)."""
    from teseo.experiment.runfile import RunFileError, file_argv, load

    try:
        flags = file_argv(load(args.config_file), args.parser)
    except RunFileError as exc:
        args.parser.error(f"--config-file {args.config_file}: {exc}")
    at = argv.index(args.command) + 1  # the subcommand's name: no global option takes it as a value
    return [*argv[:at], *flags, *argv[at:]]


if __name__ == "__main__":
    sys.exit(main())
