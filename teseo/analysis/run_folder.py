"""The run folder: what ``teseo run`` and ``teseo eval`` write, and how to read it back.

Layout (docs/running.md lists every key)::

    DIR/config.json                 the command's options, resolved (world, seeds, plan, versions)
    DIR/trials.jsonl                one JSON object per trial
    DIR/steps.jsonl                 one JSON object per step: the decision, its outcome, what was learned
    DIR/trajectories/trial_NNN.csv  ground truth per step: step, x, y, theta_deg, path_m, collision
    DIR/services.json               every service's counters (received, rejected) at the end
    DIR/checkpoint/learner.ckpt     the learner's checkpoint (written by the learner at every trial end)
    DIR/*.png                       the plots (teseo/analysis/plots.py)

Every line is written and flushed as it happens, so a crash loses at most the
line being written; readers skip a torn last line.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import time
from pathlib import Path
from typing import IO, Any, Self

log = logging.getLogger("teseo.analysis.run_folder")

TRIALS = "trials.jsonl"
STEPS = "steps.jsonl"
CONFIG = "config.json"
SERVICES = "services.json"
TRAJECTORIES = "trajectories"
CHECKPOINT = "checkpoint"
#: The true pose after each step (x, y, theta_deg), and what the robot believed (odom_*: dead reckoning).
TRAJECTORY_COLUMNS = ("step", "x", "y", "theta_deg", "path_m", "collision", "odom_x", "odom_y", "odom_theta_deg")


class RunFolderExists(FileExistsError):
    pass


def _jsonable(value: Any) -> Any:
    """NaN and inf are not JSON: they become null (a missing clearance, say)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value


def dumps(obj: Any) -> str:
    return json.dumps(_jsonable(obj), allow_nan=False)


def default_run_dir(base: str | Path = "runs", label: str = "") -> Path:
    """``runs/YYYYmmdd-HHMMSS[-label]``, with ``-2``, ``-3``... if that exists already."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    name = f"{stamp}-{label}" if label else stamp
    path = Path(base) / name
    k = 2
    while path.exists():
        path = Path(base) / f"{name}-{k}"
        k += 1
    return path


def create_run_dir(path: str | Path) -> Path:
    """Create ``path`` for a new run; refuses a folder that already holds anything (never overwrites a run)."""
    path = Path(path)
    if path.exists() and (not path.is_dir() or any(path.iterdir())):
        raise RunFolderExists(f"{path} exists and is not empty: choose another --out (a run is never overwritten)")
    (path / TRAJECTORIES).mkdir(parents=True, exist_ok=True)
    return path


class JsonLines:
    """Append-only JSON-lines file, one flushed line per record."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._f: IO[str] = self.path.open("a", encoding="utf-8")

    def write(self, record: dict) -> None:
        self._f.write(dumps(record) + "\n")
        self._f.flush()

    def close(self) -> None:
        self._f.close()


class RunWriter:
    """Writes one run folder as the run goes (trials, steps, trajectories), each line flushed."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        (self.path / TRAJECTORIES).mkdir(parents=True, exist_ok=True)
        self.trials = JsonLines(self.path / TRIALS)
        self.steps = JsonLines(self.path / STEPS)
        self._trajectory: tuple[int, IO[str], Any] | None = None

    def write_config(self, config: dict) -> None:
        (self.path / CONFIG).write_text(dumps(config) + "\n")

    def write_services(self, status: dict) -> None:
        (self.path / SERVICES).write_text(dumps(status) + "\n")

    def trajectory_row(self, trial: int, row: dict) -> None:
        if self._trajectory is None or self._trajectory[0] != trial:
            self._close_trajectory()
            f = trajectory_path(self.path, trial).open("w", newline="", encoding="utf-8")
            writer = csv.writer(f)
            writer.writerow(TRAJECTORY_COLUMNS)
            self._trajectory = (trial, f, writer)
        _, f, writer = self._trajectory
        writer.writerow([int(row[c]) if c == "collision" else row.get(c, "") for c in TRAJECTORY_COLUMNS])
        f.flush()

    def _close_trajectory(self) -> None:
        if self._trajectory is not None:
            self._trajectory[1].close()
            self._trajectory = None

    def close(self) -> None:
        self._close_trajectory()
        self.trials.close()
        self.steps.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def trajectory_path(run_dir: str | Path, trial: int) -> Path:
    return Path(run_dir) / TRAJECTORIES / f"trial_{trial:03d}.csv"


# -- reading a run back ---------------------------------------------------------------------------

def read_jsonl(path: str | Path) -> list[dict]:
    """Every complete line of a JSON-lines file (a torn last line, from a crash, is skipped)."""
    path = Path(path)
    if not path.exists():
        return []
    out = []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if not line.strip():
            continue
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            log.warning("%s:%d: not a complete JSON line (skipped)", path, number)
    return out


def read_trajectory(path: str | Path) -> list[dict]:
    """A trajectory CSV as a list of rows with numbers (step int, x/y/theta/path float, collision bool, and the
    odometry's odom_x/odom_y/odom_theta_deg where the file has them)."""
    rows = []
    with Path(path).open(newline="", encoding="utf-8") as f:
        for row in csv.DictReader(f):
            try:
                out = {"step": int(row["step"]), "x": float(row["x"]), "y": float(row["y"]),
                       "theta_deg": float(row["theta_deg"]), "path_m": float(row["path_m"]),
                       "collision": row["collision"] in ("1", "True", "true")}
                if row.get("odom_x") not in (None, ""):
                    out.update({k: float(row[k]) for k in ("odom_x", "odom_y", "odom_theta_deg")})
                rows.append(out)
            except (KeyError, TypeError, ValueError):
                break  # a torn last row
    return rows


def read_config(run_dir: str | Path) -> dict:
    path = Path(run_dir) / CONFIG
    return json.loads(path.read_text()) if path.exists() else {}


def read_trials(run_dir: str | Path) -> list[dict]:
    return read_jsonl(Path(run_dir) / TRIALS)
