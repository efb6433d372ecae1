"""How far apart coded situations are: noise at one pose vs. neighbouring poses (docs/sensing.md).

The learner's receptive-field width is chosen from these numbers. Run
``python -m teseo.analysis.sensing_stats`` for the table in docs/sensing.md.
"""

from __future__ import annotations

import math

import numpy as np

from schemas import Point2D, Pose2D
from services.sensing.core import SensingConfig, encode
from services.sensing.synthetic import bearing_to, clearance, corridor_world, synthetic_scan

GOAL = Point2D(x=11.5, y=1.0)


def corridor_poses(min_clearance: float = 0.15, spacing: float = 0.25) -> list[Pose2D]:
    """Poses on a grid over the corridor and its two rooms with at least ``min_clearance``."""
    world = corridor_world()
    poses = []
    for x in np.arange(0.25, 12.0, spacing):
        for y in np.arange(0.25, 5.0, spacing):
            if clearance(world, x, y) >= min_clearance and (y < 2.0 or abs(x - 3) < 1.5 or abs(x - 8) < 1.5):
                poses.append(Pose2D(x=float(x), y=float(y), theta_deg=0.0))
    return poses


def _code(world, pose, rng, noise, noise_at_max, config, lag_deg=0.0):
    scan = synthetic_scan(world, pose, turret_deg=bearing_to(pose, GOAL) + lag_deg, rng=rng,
                          sonar_noise=noise[0], ir_noise=noise[1], noise_at_max=noise_at_max)
    return encode(scan, GOAL, config)[0]


def situation_distances(*, seed: int = 0, noise: tuple[float, float] = (0.01, 0.03), noise_at_max: bool = False,
                        move_m: float = 0.25, lag_deg: float = 5.0, config: SensingConfig | None = None,
                        max_poses: int | None = None) -> dict[str, dict[str, np.ndarray]]:
    """Euclidean distances between codings, split into the whole 40-vector, rangers (0:32) and goal (32:40).

    * ``same``: two noisy codings at one pose;
    * ``lagged``: the same, the second scan taken with the turret ``lag_deg`` off the goal (corrected
      by resampling, so this is the interpolation's residual plus noise);
    * ``neighbour``: noisy codings at a pose and at a pose ``move_m`` away in a random direction
      (kept only if that pose is free too) — roughly consecutive steps.
    """
    config = config or SensingConfig()
    rng = np.random.default_rng(seed)
    world = corridor_world()
    poses = corridor_poses()
    if max_poses is not None:
        poses = [poses[i] for i in rng.choice(len(poses), size=min(max_poses, len(poses)), replace=False)]
    same, lagged, neighbour = [], [], []
    for pose in poses:
        a = _code(world, pose, rng, noise, noise_at_max, config)
        same.append(a - _code(world, pose, rng, noise, noise_at_max, config))
        lagged.append(a - _code(world, pose, rng, noise, noise_at_max, config, lag_deg=lag_deg))
        phi = rng.uniform(0, 2 * math.pi)
        other = Pose2D(x=pose.x + move_m * math.cos(phi), y=pose.y + move_m * math.sin(phi), theta_deg=0.0)
        if clearance(world, other.x, other.y) >= 0.1:
            neighbour.append(a - _code(world, other, rng, noise, noise_at_max, config))
    parts = {"all": slice(0, 40), "rangers": slice(0, 32), "goal": slice(32, 40)}
    return {name: {p: np.linalg.norm(np.array(diffs)[:, s], axis=1) for p, s in parts.items()}
            for name, diffs in (("same", same), ("lagged", lagged), ("neighbour", neighbour))}


def table(**kwargs) -> str:
    rows = ["| pair | part | p10 | median | p90 | max |", "|---|---|---|---|---|---|"]
    for name, parts in situation_distances(**kwargs).items():
        for part, d in parts.items():
            p10, p50, p90 = np.percentile(d, [10, 50, 90])
            rows.append(f"| {name} | {part} | {p10:.3f} | {p50:.3f} | {p90:.3f} | {d.max():.3f} |")
    return "\n".join(rows)


if __name__ == "__main__":
    print(f"{len(corridor_poses())} poses")
    for at_max in (False, True):
        print(f"\nnoise 1% sonar / 3% IR, noise on max-range readings: {at_max}\n")
        print(table(noise_at_max=at_max))
