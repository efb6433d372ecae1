"""The world in pybullet: static triangle meshes, the robot's cylinder, and batched ray casts.

Visibility to each ranger is a collision-filter group bit: a body is hit by
sonar rays only if its group has ``SONAR`` (``sonar_visible``), by infrared
rays only if it has ``IR``. The robot's own cylinder is in group ``ROBOT``
only, so no ray ever hits it. Nothing here is simulated dynamically: poses are
set kinematically, pybullet is a 3-D ray caster and the viewer (``gui=True``).
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb

from services.robot import NOMAD
from services.simulator.config import SimConfig
from services.simulator.world import Post, Wall, World, obstacle_corners

SONAR, IR, TOUCH, ROBOT = 1, 2, 4, 8

_COLORS = {"wall": (0.75, 0.75, 0.72, 1.0), "specular": (0.45, 0.65, 0.95, 1.0),
           "invisible": (0.9, 0.2, 0.2, 1.0), "robot": (0.2, 0.2, 0.25, 1.0)}


def _circle(center: tuple[float, float], radius: float, tolerance: float = 1e-3) -> np.ndarray:
    """A polygon within ``tolerance`` of the circle (at least 12 sides)."""
    sides = max(12, math.ceil(math.pi / math.acos(max(-1.0, 1.0 - tolerance / radius))))
    a = np.linspace(0.0, 2.0 * math.pi, sides, endpoint=False)
    return np.column_stack([center[0] + radius * np.cos(a), center[1] + radius * np.sin(a)])


def _prism(outline: np.ndarray, height: float, vertices: list, indices: list) -> None:
    """Append a vertical prism over a convex counter-clockwise outline to a triangle mesh."""
    n, base = len(outline), len(vertices)
    vertices.extend([float(x), float(y), 0.0] for x, y in outline)
    vertices.extend([float(x), float(y), height] for x, y in outline)
    for k in range(n):
        a, b = base + k, base + (k + 1) % n
        indices.extend([a, b, b + n, a, b + n, a + n])
    for k in range(1, n - 1):
        indices.extend([base, base + k + 1, base + k, base + n, base + n + k, base + n + k + 1])


def _quat(yaw_deg: float) -> tuple[float, float, float, float]:
    half = math.radians(yaw_deg) / 2.0
    return (0.0, 0.0, math.sin(half), math.cos(half))


class Scene:
    """A pybullet client (DIRECT, or GUI when asked) holding one world."""

    def __init__(self, world: World, config: SimConfig, gui: bool = False):
        self.config = config
        self.gui = gui
        self.cid = pb.connect(pb.GUI if gui else pb.DIRECT)
        if gui:
            pb.configureDebugVisualizer(pb.COV_ENABLE_GUI, 0, physicsClientId=self.cid)
        self.specular_by_body = np.zeros(0, dtype=bool)
        self.robot = -1
        self._last: tuple[float, float] | None = None
        self.load(world)

    # -- building -------------------------------------------------------------------------------
    def load(self, world: World) -> None:
        """Build the world: obstacles merged into one static triangle mesh per (visibility, specular) class.

        Ray casts against a BVH triangle mesh cost about half of casts against
        separate box bodies, which keeps one 10-inch step under 2 ms.
        """
        pb.resetSimulation(physicsClientId=self.cid)
        classes: dict[tuple[bool, bool, bool], tuple[list, list]] = {}
        for _, obstacle in world.obstacles():
            vertices, indices = classes.setdefault(
                (obstacle.sonar_visible, obstacle.ir_visible, obstacle.specular), ([], []))
            if isinstance(obstacle, Post):
                outline, height = _circle(obstacle.center, obstacle.radius), self.config.post_height_m
            else:
                outline = obstacle_corners(obstacle)
                height = self.config.wall_height_m if isinstance(obstacle, Wall) else self.config.box_height_m
            _prism(outline, height, vertices, indices)
        specular: dict[int, bool] = {}
        for (sonar, ir, spec), (vertices, indices) in classes.items():
            group = TOUCH | (SONAR if sonar else 0) | (IR if ir else 0)
            color = "invisible" if not (sonar and ir) else "specular" if spec else "wall"
            body = self._add_body(pb.GEOM_MESH, {"vertices": vertices, "indices": indices}, (0.0, 0.0, 0.0),
                                  group, color)
            specular[body] = spec
        # The robot's cylinder only exists for the viewer: in the ray tree it would cost ~25% of every cast.
        self.robot = self._add_robot() if self.gui else -1
        self.mesh_bodies = sorted(specular)
        self.specular_by_body = np.zeros(max([*specular, self.robot]) + 2, dtype=bool)  # [-1] is "no hit"
        for body, flag in specular.items():
            self.specular_by_body[body] = flag
        if self.gui:
            xs = [v for w in world.walls for v in (w.a[0], w.b[0])] or [0.0]
            ys = [v for w in world.walls for v in (w.a[1], w.b[1])] or [0.0]
            target = ((min(xs) + max(xs)) / 2, (min(ys) + max(ys)) / 2, 0.0)
            pb.resetDebugVisualizerCamera(max(max(xs) - min(xs), max(ys) - min(ys)) * 0.9, 0.0, -75.0, target,
                                          physicsClientId=self.cid)

    def _add_robot(self) -> int:
        return self._add_body(pb.GEOM_CYLINDER, {"radius": NOMAD.radius_m, "height": 0.6}, (0.0, 0.0, 0.3), ROBOT,
                              "robot")

    def _add_body(self, geom: int, dims: dict, position: tuple, group: int, color: str) -> int:
        shape = pb.createCollisionShape(geom, physicsClientId=self.cid, **dims)
        visual = -1
        if self.gui:
            vdims = dict(dims)
            if geom == pb.GEOM_CYLINDER:
                vdims["length"] = vdims.pop("height")
            visual = pb.createVisualShape(geom, rgbaColor=_COLORS[color], physicsClientId=self.cid, **vdims)
        body = pb.createMultiBody(0.0, shape, visual, basePosition=position, physicsClientId=self.cid)
        # Only the group matters (rays filter on it); nothing is simulated dynamically.
        pb.setCollisionFilterGroupMask(body, -1, group, -1, physicsClientId=self.cid)
        return body

    # -- per step -------------------------------------------------------------------------------
    def set_robot_pose(self, x: float, y: float, theta_deg: float, trail: bool = False) -> None:
        """Move the robot's cylinder in the viewer, drawing its trail if asked (headless: nothing to do)."""
        if self.robot < 0:
            return
        if trail and self._last is not None:
            pb.addUserDebugLine((*self._last, 0.02), (x, y, 0.02), (0.1, 0.6, 0.1), 2.0, physicsClientId=self.cid)
        self._last = (x, y)
        pb.resetBasePositionAndOrientation(self.robot, (x, y, 0.3), _quat(theta_deg), physicsClientId=self.cid)

    def cast(self, origins: np.ndarray, directions: np.ndarray, length: float, mask: int,
             specular_cos: float | None = None) -> np.ndarray:
        """Distances along horizontal rays to the first body in group ``mask`` (inf: nothing within ``length``).

        With ``specular_cos``, a ray that meets a specular body with cos(incidence) below it returns
        no echo (inf): the sound is reflected away from the sensor.
        """
        n = len(origins)
        start = np.empty((n, 3))
        start[:, :2] = origins
        start[:, 2] = self.config.sensor_height_m
        end = start.copy()
        end[:, :2] += directions * length
        ids, _, frac, _, normals = zip(*pb.rayTestBatch(start, end, numThreads=1, collisionFilterMask=mask,
                                                        physicsClientId=self.cid), strict=False)
        ids = np.array(ids)
        dist = np.array(frac) * length
        dist[ids < 0] = np.inf
        if specular_cos is not None:
            specular = self.specular_by_body[ids]  # ids == -1 maps to the trailing False
            if specular.any():
                k = np.flatnonzero(specular)
                nrm = np.array([normals[i][:2] for i in k])
                cos_inc = np.abs(np.einsum("ij,ij->i", nrm, directions[k]))
                dist[k[cos_inc < specular_cos]] = np.inf
        return dist

    def closest_gap(self, x: float, y: float, max_distance: float = 0.05) -> float:
        """pybullet's own distance from a robot cylinder at (x, y) to the nearest obstacle (tests use it)."""
        probe = self._add_robot()
        pb.resetBasePositionAndOrientation(probe, (x, y, 0.3), _quat(0.0), physicsClientId=self.cid)
        gaps = [c[8] for body in self.mesh_bodies
                for c in pb.getClosestPoints(probe, body, max_distance, physicsClientId=self.cid)]
        pb.removeBody(probe, physicsClientId=self.cid)
        return min(gaps) if gaps else math.inf

    def close(self) -> None:
        if self.cid >= 0:
            try:
                pb.disconnect(physicsClientId=self.cid)
            except pb.error:
                pass
            self.cid = -1
