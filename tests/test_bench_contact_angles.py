"""bench/contact_angles.py: where on the body the posts are met, by the truth and by the bumpers."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_a_post_met_off_the_heading_is_reported_where_the_bumpers_felt_it(tmp_path):
    # an invisible post 0.2 m beside the straight way to the goal: the body meets it about 50 deg off
    world = {"name": "post_aside", "description": "a room, an invisible post beside the way",
             "walls": [{"a": [0, 0], "b": [4, 0], "thickness": 0.1}, {"a": [4, 0], "b": [4, 2], "thickness": 0.1},
                       {"a": [4, 2], "b": [0, 2], "thickness": 0.1}, {"a": [0, 2], "b": [0, 0], "thickness": 0.1}],
             "posts": [{"center": [1.6, 1.2], "radius": 0.035, "sonar_visible": False, "ir_visible": False}],
             "boxes": [], "start": {"x": 0.5, "y": 1.0, "theta_deg": 0.0}, "goal": {"x": 3.5, "y": 1.0},
             "goal_tolerance": 0.3}
    path = tmp_path / "post_aside.json"
    path.write_text(json.dumps(world))
    done = subprocess.run([sys.executable, str(ROOT / "bench" / "contact_angles.py"), "--world", str(path),
                           "--seeds", "1", "--trials", "1"], check=False, capture_output=True, text=True, cwd=ROOT,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    first = re.search(r"the post at\s+(-?[\d.]+) deg, the bumpers say\s+(-?[\d.]+)", done.stdout)
    assert first, done.stdout
    true, said = float(first.group(1)), float(first.group(2))
    assert 30.0 < true < 70.0 and abs(said - true) < 20.0  # off the heading, and the bumpers say about where
    assert "collisions with a post" in done.stdout
