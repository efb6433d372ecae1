"""``teseo suite``'s per-world table: pure functions of the rows of ``suite.jsonl``.

:func:`world_summary` turns one world's rows into the table's numbers (reached, the median ratios of
trial 1 and of the last trials, good seeds, collisions, the reflex share, failures by cause);
:func:`summaries` does it for every world and :func:`table` prints them. The rows alone are enough, so a
finished ``suite.jsonl`` is summarised again anywhere (:mod:`teseo.experiment.suite_runner` writes it).
"""

from __future__ import annotations

import statistics
from collections.abc import Iterable, Sequence

#: the suite folder's two files (teseo.experiment.suite_runner writes them, this layer reads them)
ROWS_FILE = "suite.jsonl"
SUMMARY_FILE = "summary.json"
#: the causes of a failed trial the table counts (failure_cause)
CAUSES = ("false_arrival", "phantom_goal", "step_limit", "aborted")
LAST = 3  # the table's "last trials": the acceptance window
GOOD_RATIO = 1.15  # a good seed's bar on each of its last trials (× oracle)
#: a relapse: a trial not reached or over this (× oracle) after a trial of the same seed within the good bar
RELAPSE_RATIO = 1.5


# -- the per-world summary (pure) --------------------------------------------------------------------------
def _ratio(row: dict) -> float:
    return row["path_length_m"] / row["oracle_length_m"]


def _good_trial(row: dict, good_ratio: float) -> bool:
    return bool(row["reached"]) and _ratio(row) <= good_ratio and row["collisions"] == 0


def relapses(trials: Sequence[dict], good_ratio: float = GOOD_RATIO, lost_ratio: float = RELAPSE_RATIO) -> int:
    """One seed's trials, in order: how many are not reached or over ``lost_ratio`` × oracle after an earlier
    trial within the good bar. The robot had a route and lost it, which the last trials' median hides
    when it happens before them."""
    count, had_route = 0, False
    for row in trials:
        count += had_route and (not row["reached"] or _ratio(row) > lost_ratio)
        had_route = had_route or _good_trial(row, good_ratio)
    return count


def world_summary(rows: Iterable[dict], last: int = LAST, good_ratio: float = GOOD_RATIO) -> dict:
    """The table's numbers for one world's rows (any order; a row needs ``seed, trial, reached, steps,
    path_length_m, oracle_length_m, collisions, reflex_steps``).

    Ratios are path / oracle over every trial, reached or not (a step-limit trial's long path counts
    against it). ``trial1_median``: the median over seeds of trial 1's ratio; ``last_median``: the median over
    seeds of each seed's median ratio over its ``last`` trials; ``good_seeds``: seeds whose each of their last
    trials is reached, <= ``good_ratio`` × oracle and collision-free; ``worse_seeds``: the seeds whose median
    over their ``last`` trials is above their trial 1 (issue 23's "never worse"); ``relapses``: the trials that
    lost a route a seed had (:func:`relapses`); ``visible_collisions``: the collisions with an obstacle a ranger
    sees (issue 23: none; the rest are door posts no ranger sees); ``reflex_share``: the median over seeds of reflex steps / steps
    in their last trials. A seed with fewer trials than ``last`` uses those it has."""
    by_seed: dict[int, list[dict]] = {}
    for row in rows:
        by_seed.setdefault(row["seed"], []).append(row)
    if not by_seed:
        raise ValueError("no rows")
    trials = {s: sorted(rs, key=lambda r: r["trial"]) for s, rs in sorted(by_seed.items())}
    every = [r for rs in trials.values() for r in rs]
    tails = {s: rs[-last:] for s, rs in trials.items()}
    good = [s for s, tail in tails.items() if all(_good_trial(r, good_ratio) for r in tail)]
    first_last = {s: (_ratio(rs[0]), statistics.median(_ratio(r) for r in tails[s])) for s, rs in trials.items()}
    shares = [sum(r["reflex_steps"] for r in tail) / max(1, sum(r["steps"] for r in tail)) for tail in tails.values()]
    return {
        "seeds": len(trials),
        "trials": len(every),
        "reached_trials": sum(bool(r["reached"]) for r in every),
        "reached": sum(bool(r["reached"]) for r in every) / len(every),
        "trial1_median": statistics.median(first for first, _ in first_last.values()),
        "last_median": statistics.median(last for _, last in first_last.values()),
        "good_seeds": len(good),
        "good_seed_list": good,
        "worse_seeds": [{"seed": seed, "trial1": first, "last": last} for seed, (first, last) in first_last.items()
                        if last > first],
        "relapses": sum(relapses(rs, good_ratio) for rs in trials.values()),
        "steps": sum(r["steps"] for r in every),
        "collisions": sum(r["collisions"] for r in every),
        # of them, with an obstacle a ranger sees (None: rows from before the count, or a baseline's)
        "visible_collisions": (sum(r["visible_collisions"] for r in every)
                               if all("visible_collisions" in r for r in every) else None),
        "last_collisions": sum(r["collisions"] for tail in tails.values() for r in tail),
        "reflex_share": statistics.median(shares),
        "oracle_length_m": every[0]["oracle_length_m"],
        "failures": {cause: sum(r.get("cause", "" if r["reached"] else "step_limit") == cause for r in every)
                     for cause in CAUSES},
    }


def summaries(rows: Iterable[dict], worlds: Sequence[str] | None = None) -> dict[str, dict]:
    """:func:`world_summary` per world, in the order of ``worlds`` (default: first seen)."""
    by_world: dict[str, list[dict]] = {name: [] for name in worlds or ()}
    for row in rows:
        by_world.setdefault(row["world"], []).append(row)
    return {name: world_summary(rs) for name, rs in by_world.items() if rs}


def worse_than_first(per_world: dict[str, dict]) -> list[str]:
    """One line per world with a seed whose last trials are worse than its trial 1: the world and, per such
    seed, its trial-1 and last-trials ratios."""
    return [name + ": " + "; ".join(f"seed {w['seed']} {w['trial1']:.2f}x -> {w['last']:.2f}x" for w in s["worse_seeds"])
            for name, s in per_world.items() if s["worse_seeds"]]


def table(per_world: dict[str, dict], last: int = LAST) -> str:
    """The summaries as an aligned text table, one line per world."""
    head = ["world", "seeds", "reached", "trial 1", f"last {last}", "good seeds", "collisions",
            f"reflex share (last {last})", "failures: false arrival / phantom goal / step limit / aborted"]
    lines = [[name, str(s["seeds"]), f"{100 * s['reached']:.0f}% ({s['reached_trials']}/{s['trials']})",
              f"{s['trial1_median']:.2f}x", f"{s['last_median']:.2f}x", f"{s['good_seeds']}/{s['seeds']}",
              str(s["collisions"]), f"{s['reflex_share']:.2f}",
              " / ".join(str(s["failures"].get(c, 0)) for c in CAUSES)] for name, s in per_world.items()]
    widths = [max(len(row[i]) for row in [head, *lines]) for i in range(len(head))]

    def fmt(row: list[str]) -> str:  # the world's name to the left, numbers to the right
        return "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(row, widths, strict=True)))

    return "\n".join(fmt(row) for row in [head, *lines])
