"""``teseo worlds``: the bundled worlds with their oracle and suite; ``teseo worlds generate``: new ones.

    teseo worlds [--json]
    teseo worlds generate --seed N [--kind office|maze|clutter|mixed] [--count K] --out FILE|DIR

The simulator's modules (pybullet-free, but numpy, shapely, pydantic) are imported when the command
runs, so ``--help`` works without them.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from pathlib import Path
from typing import NoReturn

from teseo.commands.common import non_negative_int, positive_int

#: services.simulator.worldgen.KINDS (a test checks), here so that building the parser imports nothing.
KINDS: tuple[str, ...] = ("office", "maze", "clutter", "mixed")


def _one_line_errors(parser: argparse.ArgumentParser) -> None:
    """Bad options: ``teseo worlds generate: error: ...`` on one line, exit 2 (no usage block)."""
    def error(message: str) -> NoReturn:
        parser.exit(2, f"{parser.prog}: error: {message} (see --help)\n")

    parser.error = error  # type: ignore[method-assign]


def add_parser(sub) -> None:
    p = sub.add_parser("worlds", help="the bundled worlds with their oracle and suite; generate new ones",
                       description="List the bundled worlds: straight-line and oracle length (m), their ratio, "
                                   "and the suite each belongs to (services/simulator/suites.py).")
    p.add_argument("--json", action="store_true", help="print JSON instead of the table")
    p.set_defaults(func=_list)
    _one_line_errors(p)
    actions = p.add_subparsers(dest="worlds_action", metavar="ACTION")
    g = actions.add_parser("generate", help="write procedurally generated worlds (checked solvable by the oracle)",
                           description="Generate indoor worlds (rooms, doors with invisible posts and specular "
                                       "jambs, corridors, boxes; start and goal in different rooms). The same seed "
                                       "and kind give the same file, byte for byte.")
    g.add_argument("--seed", type=non_negative_int, required=True, help="seed (>= 0) of the first world")
    g.add_argument("--kind", choices=KINDS, default="mixed", help="kind of building (default mixed)")
    g.add_argument("--count", type=positive_int, default=1,
                   help="worlds for seeds N..N+K-1 (default 1); with K > 1, --out is a folder")
    g.add_argument("--out", required=True, type=Path, metavar="FILE|DIR",
                   help="the world file, or a folder (K > 1, or an existing folder): DIR/gen_<kind>_<seed>.json")
    g.set_defaults(func=_generate, generate_parser=g)
    _one_line_errors(g)


def _simulator(module: str):
    return importlib.import_module(f"services.simulator.{module}")


def _list(args: argparse.Namespace) -> int:
    try:
        rows = _simulator("listing").worlds_main()
    except (ValueError, FileNotFoundError) as exc:  # a broken world file: say which, no traceback
        print(f"teseo: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(rows, indent=2) if args.json else table(rows))
    return 0


def table(rows: list[dict]) -> str:
    """The worlds as an aligned table: name, suite, straight, oracle, ratio, description (cut to fit)."""
    header = ("world", "suite", "straight m", "oracle m", "ratio", "description")
    body = []
    for row in rows:
        straight, oracle = row.get("straight_length_m"), row.get("oracle_length_m")
        ratio = f"{oracle / straight:.2f}" if oracle and straight else "-"
        description = row.get("description", "")
        body.append((row["name"], row.get("suite") or "-", f"{straight:.2f}" if straight else "-",
                     f"{oracle:.2f}" if oracle else "-", ratio,
                     description if len(description) <= 60 else description[:59] + "…"))
    widths = [max(len(r[k]) for r in [header, *body]) for k in range(len(header))]
    numeric = {2, 3, 4}
    lines = ["  ".join(c.rjust(w) if k in numeric else c.ljust(w) for k, (c, w) in enumerate(zip(r, widths, strict=False))).rstrip()
             for r in [header, *body]]
    return "\n".join(lines)


def _generate(args: argparse.Namespace) -> int:
    worldgen = _simulator("worldgen")
    seeds = range(args.seed, args.seed + args.count)
    as_dir = args.count > 1 or args.out.is_dir()
    if not as_dir and args.out.suffix != ".json":
        args.generate_parser.error(f"argument --out: {args.out} is not a .json file (a folder needs --count K > 1 "
                                   "or must exist)")
    if as_dir:
        if args.out.exists() and not args.out.is_dir():
            args.generate_parser.error(f"argument --out: {args.out} is a file; --count {args.count} needs a folder")
        args.out.mkdir(parents=True, exist_ok=True)
    elif not args.out.parent.is_dir():
        args.generate_parser.error(f"argument --out: the folder {args.out.parent} does not exist")
    for seed in seeds:
        try:
            gen = worldgen.generate(seed, args.kind)
        except worldgen.WorldGenError as exc:
            print(f"teseo worlds generate: {exc}", file=sys.stderr)
            return 1
        path = args.out / f"{gen.world.name}.json" if as_dir else args.out
        path.write_text(worldgen.world_json(gen.data))
        print(f"{path}: oracle {gen.oracle_m:.2f} m, straight {gen.straight_m:.2f} m ({gen.detour:.2f}x)"
              + (f", draw {gen.attempt + 1}" if gen.attempt else ""), flush=True)
    return 0
