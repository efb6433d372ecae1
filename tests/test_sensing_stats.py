"""Synthetic corridor scans and the situation-distance statistics that the learner's scale is chosen from."""

from __future__ import annotations

import numpy as np
import pytest

from schemas import Point2D, Pose2D
from services.sensing.core import encode
from services.sensing.synthetic import corridor_world, synthetic_scan
from teseo.analysis.sensing_stats import corridor_poses, situation_distances


def test_synthetic_scan_in_the_corridor_reads_the_walls():
    world = corridor_world()
    scan = synthetic_scan(world, Pose2D(x=1.0, y=1.0, theta_deg=0.0), turret_deg=0.0)
    assert scan.sonar_m[4] == pytest.approx(1.0 - 0.225)  # upper wall, 1 m from the centre
    assert scan.sonar_m[12] == pytest.approx(1.0 - 0.225)  # lower wall
    assert scan.sonar_m[8] == pytest.approx(1.0 - 0.225)  # end wall behind
    assert scan.ir_m == [0.6] * 16  # nothing within the infrared's range
    x, dist, bearing = encode(scan, Point2D(x=11.0, y=1.0))
    assert dist == pytest.approx(10.0) and bearing == pytest.approx(0.0)
    assert x[16] > 0.95 and x[20] == pytest.approx(x[28])  # open ahead; the corridor is symmetric


def test_poses_are_free_and_span_corridor_and_rooms():
    poses = corridor_poses()
    assert len(poses) > 150
    assert max(p.y for p in poses) > 2.5 and min(p.y for p in poses) <= 0.5


def test_noise_at_one_pose_is_far_smaller_than_a_quarter_metre_move():
    d = situation_distances(seed=1, max_poses=80)
    same, moved = np.median(d["same"]["all"]), np.median(d["neighbour"]["all"])
    assert 0 < same < 0.25 * moved
    assert np.all(d["same"]["goal"] == 0.0)  # the goal code depends on odometry only
    assert 0.2 < moved < 1.0
