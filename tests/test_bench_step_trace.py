"""bench/step_trace.py, who chose each step of a trial: it prints the steps asked for and refuses bad ones."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _trace(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "bench" / "step_trace.py"), "--world", "office_corridor",
                           "--seed", "0", *args], check=False, capture_output=True, text=True, cwd=ROOT, timeout=300)


def test_it_prints_a_line_per_step_asked_for_with_who_chose_it():
    done = _trace("--steps", "3-7", "--json")
    assert done.returncode == 0, done.stderr
    lines = [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]
    assert [line["step"] for line in lines] == [3, 4, 5, 6, 7]
    first = lines[0]
    assert first["source"] in ("reflex", "network") and first["reason"]  # trial 1: the network grows
    assert 0.0 <= first["drift_m"] < 0.5 and isinstance(first["follower"], bool)
    assert "trial 1: reached" in done.stdout


def test_a_bad_step_range_is_a_clear_error():
    done = _trace("--steps", "7-3")
    assert done.returncode != 0
    assert "--steps takes A-B" in done.stderr
