"""Two ``teseo suite`` runs side by side, job by job: is B better than A, or is the difference noise?

A job is one world × seed. Both runs of a job start from the same seed, so the jobs pair up, and each
metric's difference is judged on the pairs (``teseo compare A B``, docs/running.md):

* **good seeds** (the suite table's rule, :func:`teseo.analysis.suite_tables.world_summary`): a paired yes/no,
  so McNemar's exact test: of the jobs good in one run only, how many are B's, and the two-sided binomial
  p-value of that split under "no difference";
* **reached trials, collisions, jobs worse than their trial 1, relapses (trials that lost a route the job
  had: :func:`teseo.analysis.suite_tables.relapses`), steps, last-3 median (× oracle)**: B − A with a 90%
  interval from a bootstrap over the jobs, stratified by world (each world's seeds resampled with
  replacement, the same pairs in A and B; worlds run on one seed only are resampled together).

Why: on five seeds a world's good seeds move by three from one seed set to the next with the same learner
(docs/notes/2026-12-25-band-and-drift.md), more than most changes move them. Pure: numpy, no files.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from teseo.analysis.suite_tables import world_summary

#: the per-job numbers compared, in the order they are printed (name, what it counts)
METRICS = (("good", "good seeds"), ("reached", "reached trials"), ("collisions", "collisions"),
           ("worse", "jobs worse than trial 1"), ("relapses", "relapses (a route lost)"), ("steps", "steps"),
           ("last_median", "last-3 median (x oracle)"))


def job_metrics(rows: Iterable[dict]) -> dict[tuple[str, int], dict[str, float]]:
    """Per (world, seed): good (0/1), reached trials, collisions, worse (0/1: its last trials' median above
    its trial 1), relapses, steps and its last trials' median ratio, by the suite table's rules."""
    by_job: dict[tuple[str, int], list[dict]] = {}
    for row in rows:
        by_job.setdefault((row["world"], int(row["seed"])), []).append(row)
    out = {}
    for job, job_rows in by_job.items():
        s = world_summary(job_rows)
        out[job] = {"good": float(s["good_seeds"]), "reached": float(s["reached_trials"]),
                    "collisions": float(s["collisions"]), "worse": float(bool(s["worse_seeds"])),
                    "relapses": float(s["relapses"]), "steps": float(s["steps"]),
                    "last_median": float(s["last_median"])}
    return out


def mcnemar_p(a_only: int, b_only: int) -> float:
    """McNemar's exact two-sided p-value: the chance of a split of the discordant pairs at least this uneven
    if either run were as likely to be the good one."""
    n = a_only + b_only
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, k) for k in range(min(a_only, b_only) + 1)) / 2.0 ** n
    return min(1.0, 2.0 * tail)


@dataclass(frozen=True)
class Difference:
    """One metric over the paired jobs: A's and B's totals (a median for ``last_median``), B − A and its 90%
    bootstrap interval."""

    metric: str
    a: float
    b: float
    diff: float
    low: float
    high: float

    @property
    def clear(self) -> bool:
        """Whether the interval leaves out 0: a difference the resampling does not undo."""
        return self.low > 0.0 or self.high < 0.0


@dataclass(frozen=True)
class Comparison:
    jobs: int
    only_a: int  # jobs only in A or only in B: not compared
    only_b: int
    good_a_only: int
    good_b_only: int
    differences: tuple[Difference, ...]

    @property
    def mcnemar_p(self) -> float:
        return mcnemar_p(self.good_a_only, self.good_b_only)


def _strata(jobs: Sequence[tuple[str, int]]) -> list[np.ndarray]:
    """The bootstrap's strata, as indices into ``jobs``: each world with two seeds or more is one; the worlds
    with one seed (a folder of generated worlds run on one seed) are pooled into one, which a resample of
    one job would leave without any spread."""
    by_world: dict[str, list[int]] = {}
    for i, (world, _) in enumerate(jobs):
        by_world.setdefault(world, []).append(i)
    strata = [np.asarray(ix) for ix in by_world.values() if len(ix) > 1]
    single = [ix[0] for ix in by_world.values() if len(ix) == 1]
    return strata + ([np.asarray(single)] if single else [])


def _stat(values: np.ndarray, metric: str) -> float:
    return float(np.median(values)) if metric == "last_median" else float(values.sum())


def compare(rows_a: Iterable[dict], rows_b: Iterable[dict], boot: int = 2000, seed: int = 0,
            worlds: Sequence[str] | None = None) -> Comparison:
    """A against B over the jobs both hold (of ``worlds`` only, if given); ``boot`` bootstrap resamples."""
    return _compare_jobs(job_metrics(rows_a), job_metrics(rows_b), boot, seed, worlds)


def compare_by_world(rows_a: Iterable[dict], rows_b: Iterable[dict], boot: int = 2000, seed: int = 0,
                     worlds: Sequence[str] | None = None) -> tuple[Comparison, dict[str, Comparison]]:
    """:func:`compare` over all jobs, and for each world both runs hold (of ``worlds`` only, if given) in
    the order A first has them; each job's numbers are worked out once."""
    rows_a, rows_b = list(rows_a), list(rows_b)
    a, b = job_metrics(rows_a), job_metrics(rows_b)
    overall = _compare_jobs(a, b, boot, seed, worlds)
    in_b = set(worlds_of(rows_b))
    names = [w for w in worlds_of(rows_a) if w in in_b and (worlds is None or w in worlds)]
    return overall, {w: _compare_jobs(a, b, boot, seed, [w]) for w in names}


def _compare_jobs(a: dict[tuple[str, int], dict[str, float]], b: dict[tuple[str, int], dict[str, float]],
                  boot: int, seed: int, worlds: Sequence[str] | None) -> Comparison:
    if boot < 1:
        raise ValueError("boot must be >= 1")
    if worlds is not None:
        a = {job: m for job, m in a.items() if job[0] in worlds}
        b = {job: m for job, m in b.items() if job[0] in worlds}
    jobs = sorted(set(a) & set(b))
    if not jobs:
        raise ValueError("the two runs have no world × seed in common")
    strata = _strata(jobs)
    rng = np.random.default_rng(seed)
    picks = np.concatenate([s[rng.integers(0, len(s), size=(boot, len(s)))] for s in strata], axis=1)
    differences = []
    for metric, _ in METRICS:
        va = np.asarray([a[job][metric] for job in jobs])
        vb = np.asarray([b[job][metric] for job in jobs])
        if metric == "last_median":
            resampled = np.median(vb[picks], axis=1) - np.median(va[picks], axis=1)
        else:
            resampled = (vb[picks] - va[picks]).sum(axis=1)
        low, high = np.quantile(resampled, [0.05, 0.95])
        differences.append(Difference(metric, _stat(va, metric), _stat(vb, metric),
                                      _stat(vb, metric) - _stat(va, metric), float(low), float(high)))
    good_a_only = sum(a[job]["good"] > b[job]["good"] for job in jobs)
    good_b_only = sum(b[job]["good"] > a[job]["good"] for job in jobs)
    return Comparison(len(jobs), len(set(a) - set(b)), len(set(b) - set(a)), good_a_only, good_b_only,
                      tuple(differences))


def as_dict(c: Comparison) -> dict:
    """The comparison as plain data (``teseo compare --json``): jobs, the McNemar counts and p-value, and per
    metric a, b, diff, low, high."""
    return {"jobs": c.jobs, "only_a": c.only_a, "only_b": c.only_b, "good_a_only": c.good_a_only,
            "good_b_only": c.good_b_only, "mcnemar_p": c.mcnemar_p,
            "metrics": {d.metric: {"a": d.a, "b": d.b, "diff": d.diff, "low": d.low, "high": d.high}
                        for d in c.differences}}


def worlds_of(rows: Iterable[dict]) -> list[str]:
    """The worlds of ``rows``, in the order first seen."""
    return list(dict.fromkeys(row["world"] for row in rows))


def report(overall: Comparison, per_world: dict[str, Comparison]) -> str:
    """The comparison as text: one line per metric over all jobs, then good seeds, collisions and relapses per
    world."""
    labels = dict(METRICS)
    lines = [f"{overall.jobs} jobs in both runs"
             + (f" ({overall.only_a} only in A, {overall.only_b} only in B: left out)"
                if overall.only_a or overall.only_b else ""),
             f"{'metric':26s} {'A':>8s} {'B':>8s} {'B - A':>8s}  90% interval"]
    for d in overall.differences:
        digits = 2 if d.metric == "last_median" else 0
        lines.append(f"{labels[d.metric]:26s} {d.a:8.{digits}f} {d.b:8.{digits}f} {d.diff:+8.{digits}f}  "
                     f"[{d.low:+.{digits}f}, {d.high:+.{digits}f}]{'' if d.clear else '  (contains 0)'}")
    lines.append(f"good in one run only: A {overall.good_a_only}, B {overall.good_b_only}; "
                 f"McNemar exact p = {overall.mcnemar_p:.2f}")
    lines.append("")
    lines.append(f"{'world':18s} {'jobs':>4s} {'good A':>6s} {'good B':>6s} {'coll. A':>7s} {'coll. B':>7s} "
                 f"{'relapses A':>10s} {'relapses B':>10s}")
    for world, c in per_world.items():
        by = {x.metric: x for x in c.differences}
        lines.append(f"{world:18s} {c.jobs:4d} {by['good'].a:6.0f} {by['good'].b:6.0f} "
                     f"{by['collisions'].a:7.0f} {by['collisions'].b:7.0f} "
                     f"{by['relapses'].a:10.0f} {by['relapses'].b:10.0f}")
    return "\n".join(lines)
