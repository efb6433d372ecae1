"""bench/map_trace.py, the diagnosis picture of one trial: it runs a trial and draws the step asked for."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _trace(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "bench" / "map_trace.py"), "--world", "office_corridor",
                           "--seed", "0", "--out", str(tmp_path / "trace.png"), *args],
                          check=False, capture_output=True, text=True, cwd=ROOT, timeout=300)


def test_it_draws_the_map_and_the_guards_way_at_the_step_asked_for(tmp_path):
    done = _trace(tmp_path, "--trial", "1", "--step", "5")
    assert done.returncode == 0, done.stderr
    assert "step 5: true" in done.stdout
    assert (tmp_path / "trace.png").stat().st_size > 10_000


def test_a_box_the_robot_never_enters_is_a_clear_error(tmp_path):
    done = _trace(tmp_path, "--trial", "1", "--box", "100,101,100,101")
    assert done.returncode != 0
    assert "no such step" in done.stderr
    assert not (tmp_path / "trace.png").exists()
