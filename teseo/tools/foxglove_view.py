"""Our messages as Foxglove's: the pure conversion behind a recording's Foxglove channels and the live view.

:class:`FoxgloveView` is fed one robot's decoded messages in arrival order and answers, for each, the
Foxglove messages it implies (:class:`Out`: a topic and a ``foxglove.messages`` object, protobuf, or a
dict, JSON). No Zenoh, no file, no clock: the recorder (``teseo.tools.playback``) writes the answers into
the MCAP file and onto the live WebSocket server (``teseo.tools.foxglove_live``). docs/recording.md lists the
channels.

Frames (REP 105): ``world`` (the simulator's map) -> ``odom`` (the dead-reckoning frame; it equals the
world frame at each reset, so the transform is the localisation correction truth * odom^-1, identity
at reset, growing with the drift) -> ``base_link`` (the odometry pose) -> ``turret`` (the rangers'
ring, at ``turret_deg``). ``base_link`` thus sits at the true pose; the dead-reckoned pose is drawn
apart (``believed`` robot and path, in world coordinates, which odometry coordinates are).

Units: metres and radians; timestamps wall-clock (Unix ns: the sender's monotonic ``stamp_ns`` plus
``wall_offset_ns``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from pydantic import BaseModel

from schemas import GroundTruth, LearnerEvent, Reinforcement, Scan, TrialControl
from services.robot import NOMAD

if TYPE_CHECKING:
    from services.simulator.world import World

TOPIC_PREFIX = "foxglove"
WORLD, PATHS, TF, SONAR, IR = "world", "paths", "tf", "sonar", "ir"
DECISIONS, REINFORCEMENT, TRIALS = "decisions", "reinforcement", "trials"
FRAMES = ("world", "odom", "base_link", "turret")
WALL_HEIGHT_M = 0.5
BOX_HEIGHT_M = 0.4
ROBOT_HEIGHT_M = 0.3

# RGBA; specular surfaces (sonar beyond the incidence limit gets no echo) are blue, what a ranger cannot see
# is translucent
GREY = (0.55, 0.55, 0.55, 1.0)
SPECULAR = (0.25, 0.45, 0.95, 1.0)
BOX = (0.6, 0.4, 0.2, 1.0)
GOAL = (0.1, 0.8, 0.2, 0.6)
ORACLE = (1.0, 0.6, 0.0, 1.0)
TRUE_PATH = (0.9, 0.1, 0.1, 1.0)
BELIEVED = (0.6, 0.2, 0.9, 0.8)
FIRST_PATH = (0.2, 0.7, 0.9, 0.8)
COLLISION = (1.0, 0.0, 0.0, 0.9)
ROBOT = (0.9, 0.9, 0.2, 0.9)


@dataclass(frozen=True)
class Out:
    """One Foxglove message: ``message`` is a ``foxglove.messages`` object (protobuf) or a dict (JSON)."""

    topic: str
    message: Any

    @property
    def is_json(self) -> bool:
        return isinstance(self.message, dict)


def topic(robot: str, name: str) -> str:
    return f"{TOPIC_PREFIX}/{robot}/{name}"


#: JSON Schemas of the JSON channels (what the Plot panel offers as fields)
_NUM = {"type": ["number", "null"]}
JSON_SCHEMAS: dict[str, dict] = {
    DECISIONS: {"type": "object", "title": "teseo.foxglove.Decision", "properties": {
        "trial": {"type": "integer"}, "step": {"type": "integer"}, "stamp_ns": {"type": "integer"},
        "source": {"type": "string"}, "module": {"type": ["integer", "null"]}, "pa_deg": _NUM, "s_deg": _NUM,
        "mu": _NUM, "sigma": _NUM, "z": _NUM, "b_j": _NUM, "b_i": _NUM, "delta": _NUM,
        "opportunity": {"type": "string"}, "reward": {"type": ["boolean", "null"]},
        "unexperienced": {"type": "boolean"}, "reason": {"type": "string"}, "goal_update": {"type": "boolean"},
        "modules": {"type": "integer"}, "exemplars": {"type": "integer"}, "free_exemplars": {"type": "integer"},
        "reflex": {"type": "integer"}}},
    REINFORCEMENT: {"type": "object", "title": "teseo.foxglove.Reinforcement", "properties": {
        "trial": {"type": "integer"}, "step": {"type": "integer"}, "z": {"type": "number"},
        "goal_distance_m": {"type": "number"}, "collision": {"type": "boolean"},
        "goal_reached": {"type": "boolean"}, "components": {"type": "object"}}},
    TRIALS: {"type": "object", "title": "teseo.foxglove.TrialSummary", "properties": {
        "trial": {"type": "integer"}, "reason": {"type": "string"}, "steps": {"type": "integer"},
        "path_m": {"type": "number"}, "oracle_m": _NUM, "path_ratio": _NUM, "collisions": {"type": "integer"},
        "reached": {"type": "boolean"}}},
}


# -- small builders ---------------------------------------------------------------------------------------

def _fm():
    import foxglove.messages as fm  # lazily: `import teseo` stays light

    return fm


def timestamp(ns: int):
    return _fm().Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def yaw_quaternion(yaw_rad: float):
    return _fm().Quaternion(x=0.0, y=0.0, z=math.sin(yaw_rad / 2.0), w=math.cos(yaw_rad / 2.0))


def pose(x: float, y: float, yaw_rad: float = 0.0, z: float = 0.0):
    fm = _fm()
    return fm.Pose(position=fm.Vector3(x=x, y=y, z=z), orientation=yaw_quaternion(yaw_rad))


def color(rgba: tuple[float, float, float, float]):
    return _fm().Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])


def _line(points: list[tuple[float, float]], rgba, thickness: float = 0.04, z: float = 0.02):
    fm = _fm()
    # the height in the pose, not in every point: a zero z is not encoded (the path is re-sent every step)
    return fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, pose=pose(0.0, 0.0, 0.0, z),
                            thickness=thickness, scale_invariant=False,
                            points=[fm.Point3(x=x, y=y) for x, y in points], color=color(rgba))


def _alpha(rgba, obstacle) -> tuple[float, float, float, float]:
    """Translucent when a ranger cannot see it (the bumpers still feel it)."""
    seen = obstacle.sonar_visible and obstacle.ir_visible
    return rgba if seen else (rgba[0], rgba[1], rgba[2], 0.3)


def wrap_rad(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def compose(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple[float, float, float]:
    """Planar pose a * b (x, y, yaw in radians)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], wrap_rad(a[2] + b[2])


def inverse(a: tuple[float, float, float]) -> tuple[float, float, float]:
    c, s = math.cos(a[2]), math.sin(a[2])
    return -c * a[0] - s * a[1], s * a[0] - c * a[1], wrap_rad(-a[2])


class DriftCorrection:
    """world -> odom (truth * odom^-1), from the true pose and the settled odometry of the same step.

    Identity at a reset (odometry := truth there); shared by the Foxglove view and the ROS 2 export.
    """

    def __init__(self) -> None:
        self.value = (0.0, 0.0, 0.0)
        self._truth: dict[tuple[int, int], tuple[float, float, float]] = {}
        self._odom: dict[tuple[int, int], tuple[float, float, float]] = {}

    def reset(self) -> None:
        self.value = (0.0, 0.0, 0.0)
        self._truth.clear()
        self._odom.clear()

    def truth(self, trial: int, step: int, pose: tuple[float, float, float]) -> bool:
        """Note a true pose; True when it completes a step (``value`` updated)."""
        self._truth[(trial, step)] = pose
        return self._update((trial, step))

    def odom(self, trial: int, step: int, pose: tuple[float, float, float]) -> bool:
        self._odom[(trial, step)] = pose
        return self._update((trial, step))

    def _update(self, key: tuple[int, int]) -> bool:
        if key not in self._truth or key not in self._odom:
            return False
        self.value = compose(self._truth.pop(key), inverse(self._odom.pop(key)))
        return True


def xyt(p) -> tuple[float, float, float]:
    """A Pose2D as (x, y, yaw in radians)."""
    return p.x, p.y, math.radians(p.theta_deg)


# -- the world ------------------------------------------------------------------------------------------

def world_entities(world: World | None, goal: tuple[float, float], tolerance_m: float, stamp_ns: int,
                   oracle: list[tuple[float, float]] | None) -> list:
    """The scene of one trial: walls (specular blue), posts, boxes, the goal, the oracle's path, the robot."""
    from services.simulator.world import wall_rectangle

    fm = _fm()
    ts = timestamp(stamp_ns)

    def entity(name: str, frame: str = "world", **primitives):
        return fm.SceneEntity(timestamp=ts, frame_id=frame, id=name, frame_locked=frame != "world", **primitives)

    entities = []
    if world is not None:
        walls = []
        for w in world.walls:
            (cx, cy), (length, thick), yaw = wall_rectangle(w)
            walls.append(fm.CubePrimitive(pose=pose(cx, cy, math.radians(yaw), WALL_HEIGHT_M / 2),
                                          size=fm.Vector3(x=length, y=thick, z=WALL_HEIGHT_M),
                                          color=color(_alpha(SPECULAR if w.specular else GREY, w))))
        posts = [fm.CylinderPrimitive(pose=pose(p.center[0], p.center[1], 0.0, WALL_HEIGHT_M / 2),
                                      size=fm.Vector3(x=2 * p.radius, y=2 * p.radius, z=WALL_HEIGHT_M),
                                      bottom_scale=1.0, top_scale=1.0,
                                      color=color(_alpha(SPECULAR if p.specular else GREY, p))) for p in world.posts]
        boxes = [fm.CubePrimitive(pose=pose(b.center[0], b.center[1], math.radians(b.yaw_deg), BOX_HEIGHT_M / 2),
                                  size=fm.Vector3(x=b.size[0], y=b.size[1], z=BOX_HEIGHT_M),
                                  color=color(_alpha(SPECULAR if b.specular else BOX, b))) for b in world.boxes]
        entities += [entity("walls", cubes=walls), entity("posts", cylinders=posts), entity("boxes", cubes=boxes)]
    if oracle:
        entities.append(entity("oracle", lines=[_line(oracle, ORACLE, 0.03, 0.01)]))
    entities.append(entity("goal", cylinders=[fm.CylinderPrimitive(
        pose=pose(goal[0], goal[1], 0.0, 0.01), size=fm.Vector3(x=2 * tolerance_m, y=2 * tolerance_m, z=0.02),
        bottom_scale=1.0, top_scale=1.0, color=color(GOAL))],
        texts=[fm.TextPrimitive(pose=pose(goal[0], goal[1], 0.0, 0.3), billboard=True, font_size=14.0,
                                scale_invariant=True, color=color((1, 1, 1, 1)), text="goal")]))
    r = NOMAD.radius_m
    entities.append(entity("robot", "base_link", cylinders=[fm.CylinderPrimitive(
        pose=pose(0.0, 0.0, 0.0, ROBOT_HEIGHT_M / 2), size=fm.Vector3(x=2 * r, y=2 * r, z=ROBOT_HEIGHT_M),
        bottom_scale=1.0, top_scale=1.0, color=color(ROBOT))],
        arrows=[fm.ArrowPrimitive(pose=pose(0.0, 0.0, 0.0, ROBOT_HEIGHT_M + 0.01), shaft_length=r, shaft_diameter=0.03,
                                  head_length=0.08, head_diameter=0.08, color=color((0.1, 0.1, 0.1, 1)))]))
    return entities


# -- the view -------------------------------------------------------------------------------------------------

@dataclass
class _Trial:
    trial: int
    truth: list[tuple[float, float]] = field(default_factory=list)
    believed: list[tuple[float, float]] = field(default_factory=list)
    collisions: list[tuple[float, float]] = field(default_factory=list)
    path_m: float = 0.0
    oracle_m: float | None = None
    last_believed: tuple[float, float, float] | None = None


class FoxgloveView:
    """One robot's Foxglove channels, from its messages in arrival order (see the module's docstring).

    ``world_for_trial(trial)`` gives the world a trial runs in (None: unknown, the scene then has the goal
    and the robot but no walls); the oracle's path and length are computed once per world.
    """

    def __init__(self, robot: str, *, wall_offset_ns: int = 0,
                 world_for_trial: Callable[[int], World | None] | None = None):
        self.robot = robot
        self.wall_offset_ns = wall_offset_ns
        self.world_for_trial = world_for_trial or (lambda trial: None)
        self._oracles: dict[str, tuple[list[tuple[float, float]] | None, float | None]] = {}
        self._trial: _Trial | None = None
        self._first_path: list[tuple[float, float]] | None = None
        self._correction = DriftCorrection()  # world -> odom

    def t(self, name: str) -> str:
        return topic(self.robot, name)

    def wall(self, stamp_ns: int) -> int:
        return stamp_ns + self.wall_offset_ns

    def feed(self, message: BaseModel) -> list[Out]:
        """The Foxglove messages ``message`` implies (none for the topics that have no view)."""
        handler = {TrialControl: self._trial_control, GroundTruth: self._truth, Scan: self._scan,
                   LearnerEvent: self._decision, Reinforcement: self._reinforcement}.get(type(message))
        return handler(message) if handler is not None else []

    def _oracle(self, world: World | None) -> tuple[list[tuple[float, float]] | None, float | None]:
        if world is None:
            return None, None
        if world.name not in self._oracles:
            from services.simulator.oracle import OracleError, oracle_path

            try:
                path = oracle_path(world)
                self._oracles[world.name] = path, sum(math.dist(a, b) for a, b in itertools.pairwise(path))
            except OracleError:
                self._oracles[world.name] = None, None
        return self._oracles[world.name]

    def _trial_control(self, msg: TrialControl) -> list[Out]:
        fm = _fm()
        h = msg.header
        ts = self.wall(h.stamp_ns)
        if msg.event == "end":
            trial = self._trial if self._trial is not None and self._trial.trial == h.trial else _Trial(h.trial)
            if self._first_path is None and trial.truth:
                self._first_path = list(trial.truth)
            ratio = trial.path_m / trial.oracle_m if trial.oracle_m else None
            return [Out(self.t(TRIALS), {"trial": h.trial, "reason": msg.reason, "steps": h.step,
                                         "path_m": trial.path_m, "oracle_m": trial.oracle_m, "path_ratio": ratio,
                                         "collisions": len(trial.collisions), "reached": msg.reason == "goal"})]
        world = self.world_for_trial(h.trial)
        oracle, oracle_m = self._oracle(world)
        self._trial = _Trial(h.trial, oracle_m=oracle_m)
        self._correction.reset()  # odometry := truth at the reset
        # the goal is in the odometry frame, which is the world frame at the reset
        entities = world_entities(world, (msg.goal.x, msg.goal.y), msg.goal_tolerance_m, ts, oracle)
        if self._first_path is not None and len(self._first_path) > 1:  # the first trial's, to compare with
            entities.append(fm.SceneEntity(timestamp=timestamp(ts), frame_id="world", id="first_path",
                                           lines=[_line(self._first_path, FIRST_PATH, 0.03, 0.015)]))
        scene = fm.SceneUpdate(deletions=[fm.SceneEntityDeletion(timestamp=timestamp(ts),
                                                                 type=fm.SceneEntityDeletionType.All)],
                               entities=entities)
        return [Out(self.t(WORLD), scene), self._paths(ts)]  # the previous trial's path cleared

    def _current(self, trial: int) -> _Trial:
        if self._trial is None or self._trial.trial != trial:  # joined mid-trial (a recorder started late)
            self._trial = _Trial(trial)
        return self._trial

    def _paths(self, stamp_wall_ns: int) -> Out:
        """The true path so far, the believed (dead-reckoned) one, the collisions, the believed robot.

        The whole path in each message (once a step), so that a seek in a recording shows it all."""
        fm = _fm()
        ts = timestamp(stamp_wall_ns)
        trial = self._trial or _Trial(0)
        lines = []
        if len(trial.truth) > 1:
            lines.append(_line(trial.truth, TRUE_PATH))
        if len(trial.believed) > 1:
            lines.append(_line(trial.believed, BELIEVED, 0.025, 0.03))
        entities = [fm.SceneEntity(timestamp=ts, frame_id="world", id="path", lines=lines)]
        entities.append(fm.SceneEntity(timestamp=ts, frame_id="world", id="collisions", spheres=[
            fm.SpherePrimitive(pose=pose(x, y, 0.0, 0.15), size=fm.Vector3(x=0.15, y=0.15, z=0.15),
                               color=color(COLLISION)) for x, y in trial.collisions]))
        if trial.last_believed is not None:
            x, y, yaw = trial.last_believed
            r = NOMAD.radius_m
            entities.append(fm.SceneEntity(timestamp=ts, frame_id="world", id="believed_robot", cylinders=[
                fm.CylinderPrimitive(pose=pose(x, y, yaw, 0.01), size=fm.Vector3(x=2 * r, y=2 * r, z=0.02),
                                     bottom_scale=1.0, top_scale=1.0, color=color(BELIEVED))]))
        return Out(self.t(PATHS), fm.SceneUpdate(entities=entities))

    def _transform(self, stamp_wall_ns: int, parent: str, child: str, p: tuple[float, float, float]):
        fm = _fm()
        return fm.FrameTransform(timestamp=timestamp(stamp_wall_ns), parent_frame_id=parent, child_frame_id=child,
                                 translation=fm.Vector3(x=p[0], y=p[1], z=0.0), rotation=yaw_quaternion(p[2]))

    def _corrected(self, ts: int) -> list[Out]:
        """world -> odom and the paths, once the true pose and the odometry of a step are both known."""
        return [Out(self.t(TF), _fm().FrameTransforms(transforms=[self._transform(ts, "world", "odom",
                                                                                  self._correction.value)])),
                self._paths(ts)]

    def _truth(self, msg: GroundTruth) -> list[Out]:
        h = msg.header
        ts = self.wall(h.stamp_ns)
        trial = self._current(h.trial)
        trial.truth.append((msg.pose.x, msg.pose.y))
        trial.path_m += msg.path_m
        if msg.collision:
            trial.collisions.append((msg.pose.x, msg.pose.y))
        return self._corrected(ts) if self._correction.truth(h.trial, h.step, xyt(msg.pose)) else []

    def _scan(self, msg: Scan) -> list[Out]:
        fm = _fm()
        h = msg.header
        ts = self.wall(h.stamp_ns)
        trial = self._current(h.trial)
        odom = xyt(msg.odom)
        out = []
        if msg.phase == "settled":
            trial.believed.append((msg.odom.x, msg.odom.y))
            trial.last_believed = odom
            if self._correction.odom(h.trial, h.step, odom):
                out += self._corrected(ts)
        turret = (0.0, 0.0, turret_yaw(msg))
        out.append(Out(self.t(TF), fm.FrameTransforms(transforms=[
            self._transform(ts, "world", "odom", self._correction.value),
            self._transform(ts, "odom", "base_link", odom), self._transform(ts, "base_link", "turret", turret)])))
        out += [Out(self.t(SONAR), laser_scan(msg.sonar_m, ts)), Out(self.t(IR), laser_scan(msg.ir_m, ts))]
        return out

    def _decision(self, msg: LearnerEvent) -> list[Out]:
        h = msg.header
        body = msg.model_dump(mode="json", exclude={"header"})
        # a number for the Plot panel: 1 when a reflex chose, 0 the network
        body.update(trial=h.trial, step=h.step, stamp_ns=h.stamp_ns, reflex=int(msg.source == "reflex"))
        return [Out(self.t(DECISIONS), body)]

    def _reinforcement(self, msg: Reinforcement) -> list[Out]:
        h = msg.header
        return [Out(self.t(REINFORCEMENT), {"trial": h.trial, "step": h.step, "z": msg.z,
                                            "goal_distance_m": msg.goal_distance_m, "collision": msg.collision,
                                            "goal_reached": msg.goal_reached, "components": dict(msg.components)})]


def turret_yaw(scan: Scan) -> float:
    """The turret's yaw on the base (radians): ``turret_deg`` is absolute, in the odometry frame."""
    return wrap_rad(math.radians(scan.turret_deg - scan.odom.theta_deg))


def ranges_from_origin(readings_m: list[float], radius_m: float = NOMAD.radius_m) -> list[float]:
    """Our rangers measure from the robot's surface; Foxglove (and ROS) from the frame's origin."""
    return [r + radius_m for r in readings_m]


def laser_scan(readings_m: list[float], stamp_wall_ns: int):
    """16 rangers 22.5 degrees apart, counter-clockwise from the turret's heading, in the ``turret`` frame."""
    n = len(readings_m)
    return _fm().LaserScan(timestamp=timestamp(stamp_wall_ns), frame_id="turret", pose=pose(0.0, 0.0),
                           start_angle=0.0, end_angle=2.0 * math.pi * (n - 1) / n,
                           ranges=ranges_from_origin(readings_m))


def encoded(out: Out) -> tuple[str, str, bytes, str, bytes]:
    """(schema name, schema encoding, schema data, message encoding, message bytes) of ``out``."""
    import json

    if out.is_json:
        name = out.topic.rsplit("/", 1)[-1]
        schema = JSON_SCHEMAS.get(name, {"type": "object"})
        return (schema.get("title", "teseo.Json"), "jsonschema", json.dumps(schema).encode(), "json",
                json.dumps(out.message, allow_nan=False, separators=(",", ":")).encode())
    schema = type(out.message).get_schema()
    return schema.name, schema.encoding, bytes(schema.data), "protobuf", out.message.encode()
