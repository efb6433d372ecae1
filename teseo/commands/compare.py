"""``teseo compare``: two ``teseo suite`` runs, job by job, with how sure the difference is.

    teseo compare A B [--world W ...] [--boot N] [--seed S] [--json]

A and B are suite folders (or their suite.jsonl). The logic is :mod:`teseo.analysis.suite_compare`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser(
        "compare", help="two teseo suite runs job by job: B - A per metric, with a bootstrap interval",
        description="Pairs the jobs (world x seed) two `teseo suite` runs share and prints, per metric, A, B, "
                    "B - A and a 90% interval from a bootstrap over the jobs stratified by world; for good "
                    "seeds also McNemar's exact test. Then good seeds, collisions and relapses per world.")
    p.add_argument("a", metavar="A", help="the first suite folder (or its suite.jsonl)")
    p.add_argument("b", metavar="B", help="the second suite folder (or its suite.jsonl)")
    p.add_argument("--world", action="append", default=None, metavar="W", help="only this world (repeatable)")
    p.add_argument("--boot", type=int, default=2000, metavar="N", help="bootstrap resamples (default 2000)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="the bootstrap's seed (default 0)")
    p.add_argument("--json", action="store_true", help="print JSON (overall and per world) instead of tables")
    p.set_defaults(func=cmd_compare)


def _rows(spec: str) -> list[dict]:
    from teseo.analysis.run_folder import read_jsonl
    from teseo.analysis.suite_tables import ROWS_FILE

    path = Path(spec)
    path = path / ROWS_FILE if path.is_dir() else path
    if not path.is_file():
        raise SystemExit(f"teseo compare: {spec}: no {ROWS_FILE} there")
    rows = read_jsonl(path)
    if not rows:
        raise SystemExit(f"teseo compare: {path} holds no rows")
    return rows


def cmd_compare(args: argparse.Namespace) -> int:
    from teseo.analysis.suite_compare import as_dict, compare_by_world, report

    if args.boot < 1:
        raise SystemExit("teseo compare: --boot must be >= 1")
    rows_a, rows_b = _rows(args.a), _rows(args.b)
    try:
        overall, per_world = compare_by_world(rows_a, rows_b, args.boot, args.seed, args.world)
    except ValueError as exc:
        raise SystemExit(f"teseo compare: {exc}") from None
    if args.json:
        print(json.dumps({"overall": as_dict(overall), "worlds": {w: as_dict(c) for w, c in per_world.items()}},
                         indent=2))
    else:
        print(report(overall, per_world))
    return 0
