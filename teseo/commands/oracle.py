"""``teseo oracle``: the shortest collision-free path of a world, on its known map.
"""

from __future__ import annotations

from teseo.commands.common import simulator_cli


def add_parser(sub) -> None:
    p = sub.add_parser("oracle", help="shortest collision-free path of a world, on its known map")
    p.add_argument("--world", required=True, help="bundled world name or path to a world JSON file")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=lambda args: simulator_cli("oracle_main", args.world, as_table=not args.json))
