"""TESEO's navigation task as a Gymnasium environment (one process, no Zenoh).

    import gymnasium, teseo.gym
    env = gymnasium.make("teseo/OfficeCorridor-v0")           # registered by ``import teseo.gym``
    env = gymnasium.make("teseo.gym:teseo/OfficeCorridor-v0")  # the same, without the import
    env = make_env("office_corridor", max_steps=400, noise_scale=1.0, seed=0)  # any bundled world or path

The environment runs :class:`services.local_robot.LocalRobot`: the simulator's body, sensing's coding,
safety's gate and emergency routine and the evaluator, the same cores and messages as a
``teseo run``, in the control-step protocol's order.

* **observation**: the 40 inputs of the paper (``Situation.x``), ``Box(0, 1, (40,), float32)``:
  16 infrared, 16 sonar (component 0 of each looks at the goal), and 8 that coarse-code the
  goal distance. Nothing else: the goal distance is in the observation only through those 8.
* **action**: ``Box(-1, 1, (1,), float32)``; ``a * 180`` degrees is the direction of the step
  relative to the vector from the robot to the goal (0: straight at the goal), which safety's
  gate turns into the absolute heading; every step is one 0.254 m translation (less when the
  emergency routine or a contact stops it). Values outside [-1, 1] are clipped.
* **reward**: the evaluator's z in [-3, 0] (a collision gives -3).
* **terminated**: the evaluator says the goal is reached (the *believed* goal distance <= the world's
  tolerance: what the robot perceives ends the episode);
  **truncated**: ``max_steps`` steps without it (400, ``teseo run``'s default).
* **info**: ``path_length_m`` (true distance of the episode so far, retractions included),
  ``collisions``, ``emergency_stops``, ``pose`` (true x, y, theta_deg), ``odom_pose``,
  ``goal_distance_m`` (odometric, as the evaluator sees it), ``steps``, ``body_seed`` (a function
  of the seed and the actions only: the episode's trial number is ``env.trial``),
  ``true_goal_distance_m``; after a step also ``collision``, ``emergency_stop``, ``z_terms`` and
  ``is_success``: the episode ended with the body *truly* within the tolerance
  (:mod:`services.evaluator.outcome`; a believed arrival elsewhere is ``false_arrival``).

Every bundled world has an id (``teseo/<CamelCaseName>-v0``: :data:`ENVS`), each with
``spec.max_episode_steps`` 400. ``render_mode="rgb_array"`` makes :meth:`TeseoNavEnv.render` return a
top-down image of the world, the robot, its rangers and its path. With stable-baselines3 (the
``baselines`` extra; ``bench/deep_rl.py`` does more)::

    from stable_baselines3 import PPO
    PPO("MlpPolicy", gymnasium.make("teseo/OfficeCorridor-v0"), seed=0).learn(50_000)

The start and the goal are fixed (the world's); ``reset(options={"pose": (x, y, theta_deg)})``
starts elsewhere. ``reset(seed=s)`` seeds the body's sensor and odometry noise with ``s`` (the
seed a ``ResetRequest`` would carry); ``reset()`` draws the body's seed from the environment's
``np_random``, so a seeded first reset makes every later episode reproducible too.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

if TYPE_CHECKING:  # the simulator (pybullet) is imported when an environment is made, not to register one
    from services.simulator.world import World

DEFAULT_MAX_STEPS = 400  # teseo run's default step limit
MAX_DIRECTION_DEG = 180.0  # action 1.0 is this many degrees from the goal direction

def env_id(world: str) -> str:
    """``office_corridor`` -> ``teseo/OfficeCorridor-v0``."""
    return "teseo/" + "".join(part.capitalize() for part in world.split("_")) + "-v0"


def _bundled_worlds() -> list[str]:
    """The simulator's bundled worlds, read from its package data without importing it (no pybullet): the
    folder is found from the ``services`` package, which imports nothing."""
    import services

    folder = Path(services.__file__).resolve().parent / "simulator" / "worlds"
    return sorted(p.name.removesuffix(".json") for p in folder.iterdir() if p.name.endswith(".json"))


#: Registered ids and their worlds (``register_envs``): one per bundled world.
ENVS: dict[str, str] = {env_id(world): world for world in _bundled_worlds()}


class TeseoNavEnv(gym.Env[np.ndarray, np.ndarray]):
    """Go from the world's start to its goal with TESEO's sensors, step length and reinforcement."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array", "human"], "render_fps": 4}

    def __init__(self, world: World | str | Path = "office_corridor", *, max_steps: int = DEFAULT_MAX_STEPS,
                 noise_scale: float = 1.0, seed: int | None = None, robot: str = "r1",
                 render_mode: str | None = None):
        if max_steps < 1:
            raise ValueError("max_steps must be >= 1")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode {render_mode!r} is not supported (None, 'rgb_array' or 'human')")
        from schemas import N_INPUTS
        from services.local_robot import LocalRobot

        self.render_mode = render_mode
        self.max_steps = max_steps
        self.local = LocalRobot(str(world) if isinstance(world, Path) else world, seed=seed or 0,
                                noise_scale=noise_scale, robot=robot)
        self.observation_space = spaces.Box(0.0, 1.0, shape=(N_INPUTS,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self._first_seed = seed  # used by the first reset when it gets no seed
        self._trial = 0
        self._active = False
        self._steps = 0
        self._path = 0.0
        self._collisions = 0
        self._stops = 0
        self._body_seed = 0
        self._pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._path_xy: list[tuple[float, float]] = []  # the episode's true positions, for render()
        self._window: tuple | None = None  # render_mode "human": the pyplot figure and its image
        self._reading = None  # the last settled scan the body gave (its ranges, for render())
        if render_mode is not None:  # keep each settled scan on its way to sensing; nothing else changes
            settle = self.local._settle

            def keep(reading):
                self._reading = reading
                return settle(reading)

            self.local._settle = keep

    @property
    def trial(self) -> int:
        """The episode's trial number (1, 2, ...: the headers of its messages)."""
        return self._trial

    @property
    def world(self) -> World:
        return self.local.world

    def _obs(self) -> np.ndarray:
        return np.asarray(self.local.situation.x, dtype=np.float32)

    def _info(self) -> dict[str, Any]:
        s = self.local.situation
        return {"path_length_m": self._path, "collisions": self._collisions, "emergency_stops": self._stops,
                "pose": self._pose, "odom_pose": (s.odom.x, s.odom.y, s.odom.theta_deg),
                "goal_distance_m": s.goal_distance_m, "true_goal_distance_m": self._true_gap(), "steps": self._steps,
                "body_seed": self._body_seed}

    def _true_gap(self) -> float:
        goal = self.local.world.goal
        return math.hypot(self._pose[0] - goal.x, self._pose[1] - goal.y)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is None and self._trial == 0:
            seed = self._first_seed
        super().reset(seed=seed)
        if self._active:
            self.local.end_trial("aborted")
        self._body_seed = int(seed) if seed is not None else int(self.np_random.integers(0, 2**32))
        options = options or {}
        pose = options.get("pose")
        self._trial += 1
        _, truth, _ = self.local.start_trial(self._trial, max_steps=self.max_steps, seed=self._body_seed,
                                             pose=tuple(float(v) for v in pose) if pose is not None else None)
        self._active = True
        self._steps, self._path, self._collisions, self._stops = 0, 0.0, 0, 0
        self._pose = (truth.pose.x, truth.pose.y, truth.pose.theta_deg)
        self._path_xy = [self._pose[:2]]
        if self.render_mode == "human":
            self.render()
        return self._obs(), self._info()

    def step(self, action):
        if not self._active:
            raise RuntimeError("the episode is over (or never started): call reset()")
        a = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))
        result = self.local.step(a * MAX_DIRECTION_DEG, source="baseline")
        self._steps += 1
        self._path += result.truth.path_m
        self._collisions += int(result.report.collision)
        self._stops += int(result.report.stopped)
        pose = result.truth.pose
        self._pose = (pose.x, pose.y, pose.theta_deg)
        self._path_xy.append(self._pose[:2])
        r = result.reinforcement
        terminated = bool(r.goal_reached)
        truncated = not terminated and self._steps >= self.max_steps
        if terminated or truncated:
            self.local.end_trial("goal" if terminated else "step_limit")
            self._active = False
        info = self._info()
        success = (terminated or truncated) and info["true_goal_distance_m"] <= self.local.world.goal_tolerance
        info.update(collision=result.report.collision, emergency_stop=result.report.stopped,
                    z_terms=dict(r.components), is_success=bool(success),
                    false_arrival=bool(terminated and not success))
        if self.render_mode == "human":
            self.render()
        return self._obs(), float(r.z), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """``rgb_array``: a top-down (H, W, 3) uint8 image of the world, the goal, the robot's true pose, its
        rangers' last readings (sonar blue, infrared red) and its path this episode. ``human``: the same image
        in a matplotlib window (drawn by every reset and step, as Gymnasium's convention is; returns None).
        None without a mode."""
        if self.render_mode is None:
            return None
        frame = self._frame()
        if self.render_mode == "human":
            self._show(frame)
            return None
        return frame

    def _show(self, frame: np.ndarray) -> None:
        """The frame in a pyplot window (the display's backend; under Agg, off-screen), paced at render_fps."""
        import matplotlib.pyplot as plt

        if self._window is None or not plt.fignum_exists(self._window[0].number):
            fig, ax = plt.subplots(figsize=(8, 4.5))
            ax.set_axis_off()
            self._window = (fig, ax.imshow(frame))
        else:
            self._window[1].set_data(frame)
        plt.pause(1.0 / self.metadata["render_fps"])

    def _frame(self) -> np.ndarray:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.patches import Circle

        from services.robot import NOMAD
        from teseo.analysis.world_plot import draw_world

        fig = Figure(figsize=(8, 4.5), dpi=80)  # no pyplot: the caller's backend stays as it is
        canvas = FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        draw_world(ax, self.local.world)
        if len(self._path_xy) > 1:
            ax.plot(*zip(*self._path_xy, strict=False), "-", color="#1f77b4", lw=1.5)
        x, y, theta = self._pose
        if self._reading is not None:  # sensor i along the turret + 22.5 i deg; the turret is in odometry's frame
            odom = self.local.situation.odom
            turret = self._reading.turret_deg + theta - odom.theta_deg
            for ranges, colour in ((self._reading.sonar_m, "#1f77b4"), (self._reading.ir_m, "#d62728")):
                for i, r in enumerate(ranges):
                    a = math.radians(turret + 22.5 * i)
                    ax.plot([x, x + r * math.cos(a)], [y, y + r * math.sin(a)], "-", color=colour, lw=0.6,
                            alpha=0.5)
        ax.add_patch(Circle((x, y), NOMAD.radius_m, fill=False, color="k", lw=1.5))
        ax.plot([x, x + NOMAD.radius_m * math.cos(math.radians(theta))],
                [y, y + NOMAD.radius_m * math.sin(math.radians(theta))], "-", color="k", lw=1.5)
        ax.set_title(f"{self.local.world.name}: step {self._steps}, path {self._path:.2f} m", fontsize=9)
        fig.tight_layout()
        canvas.draw()
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        if getattr(self, "_window", None) is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window[0])
            self._window = None
        if getattr(self, "local", None) is not None:
            self.local.close()
            self.local = None
        super().close()


def make_env(world: World | str | Path = "office_corridor", *, max_steps: int = DEFAULT_MAX_STEPS,
             noise_scale: float = 1.0, seed: int | None = None, robot: str = "r1",
             render_mode: str | None = None) -> TeseoNavEnv:
    """The environment on ``world`` (a bundled name, a world JSON file or a loaded World), unwrapped.

    ``seed`` seeds the first ``reset()`` that is given none (and with it every later episode).
    """
    return TeseoNavEnv(world, max_steps=max_steps, noise_scale=noise_scale, seed=seed, robot=robot,
                       render_mode=render_mode)


def register_envs() -> None:
    """Register :data:`ENVS` with Gymnasium (idempotent); importing this module calls it."""
    for name, world in ENVS.items():
        if name not in gym.registry:
            # spec.max_episode_steps: what TimeLimit, and libraries that read the spec (SB3), see.
            gym.register(id=name, entry_point="teseo.gym.env:TeseoNavEnv", kwargs={"world": world},
                         max_episode_steps=DEFAULT_MAX_STEPS)


register_envs()  # so that "teseo.gym.env:teseo/OfficeCorridor-v0" works even where teseo did not register
