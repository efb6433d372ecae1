"""The Gymnasium environment: registration, the env checker, the same trajectory as LocalRobot, episode ends."""

from __future__ import annotations

import math
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import teseo.gym  # noqa: F401 -- registers the environments
from services.local_robot import LocalRobot
from teseo.gym.env import ENVS, TeseoNavEnv, make_env


@pytest.fixture
def env():
    e = make_env("office_corridor", max_steps=30, seed=0)
    yield e
    e.close()


def test_the_env_passes_gymnasium_s_env_checker_without_warnings():
    e = gym.make("teseo/OfficeCorridor-v0", max_steps=15)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(e.unwrapped)
    e.close()


@pytest.mark.parametrize("env_id", ["teseo/OfficeCorridor-v0", "teseo.gym:teseo/OfficeCorridor-v0"])
def test_gymnasium_make_builds_the_office_corridor_task(env_id):
    e = gym.make(env_id, max_steps=5)
    assert isinstance(e.unwrapped, TeseoNavEnv) and e.unwrapped.world.name == "office_corridor"
    assert e.observation_space == gym.spaces.Box(0.0, 1.0, (40,), np.float32)
    assert e.action_space == gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    obs, info = e.reset(seed=3)
    assert obs.dtype == np.float32 and e.observation_space.contains(obs)
    assert info["pose"] == (0.8, 0.8, 0.0) and info["path_length_m"] == 0.0
    e.close()


def test_every_registered_id_loads_its_world():
    for env_id, world in ENVS.items():
        e = gym.make(env_id, max_steps=2)
        assert e.unwrapped.world.name == world
        e.close()


def test_fixed_actions_give_the_trajectory_and_rewards_of_local_robot(env):
    actions = [0.0, 0.25, -0.5, 1.0, -1.0, 0.1, 0.0, 0.6, -0.3, 0.0, 0.0, 0.2]
    local = LocalRobot("office_corridor", seed=99)
    _, truth, situation = local.start_trial(1, max_steps=30, seed=7)
    obs, info = env.reset(seed=7)
    assert np.array_equal(obs, np.asarray(situation.x, dtype=np.float32))
    assert info["pose"] == (truth.pose.x, truth.pose.y, truth.pose.theta_deg)
    path = 0.0
    for a in np.array(actions, dtype=np.float32):
        expected = local.step(float(a) * 180.0, source="baseline")  # the action's float32 value, times 180
        obs, reward, terminated, _, info = env.step(np.array([a]))
        path += expected.truth.path_m
        assert np.array_equal(obs, np.asarray(expected.situation.x, dtype=np.float32))
        assert reward == expected.reinforcement.z
        assert terminated == expected.reinforcement.goal_reached
        p = expected.truth.pose
        assert info["pose"] == (p.x, p.y, p.theta_deg)
        assert info["path_length_m"] == pytest.approx(path)
        assert info["goal_distance_m"] == expected.situation.goal_distance_m
    local.close()


def test_actions_are_clipped_to_plus_minus_one(env):
    env.reset(seed=4)
    clipped = env.step(np.array([7.0], dtype=np.float32))
    env.reset(seed=4)
    exact = env.step(np.array([1.0], dtype=np.float32))
    assert np.array_equal(clipped[0], exact[0]) and clipped[4]["pose"] == exact[4]["pose"]


def test_the_step_limit_truncates_and_the_episode_must_then_be_reset():
    e = make_env(max_steps=3, seed=0)
    e.reset(seed=2)
    ends = [e.step(np.array([1.0], dtype=np.float32))[2:4] for _ in range(3)]  # straight away from the goal
    assert ends == [(False, False), (False, False), (False, True)]
    with pytest.raises(RuntimeError, match="reset"):
        e.step(np.array([0.0], dtype=np.float32))
    e.reset()
    assert e.trial == 2
    e.close()


def test_reaching_the_goal_terminates_with_success_in_info(env):
    goal = env.world.goal
    _, info = env.reset(seed=1, options={"pose": (goal.x - 0.6, goal.y, 0.0)})
    assert info["true_goal_distance_m"] == pytest.approx(0.6, abs=1e-6)
    assert info["goal_distance_m"] == pytest.approx(0.6, abs=0.1)  # the beacon's reading (5% range noise)
    for _ in range(10):
        _, reward, terminated, truncated, info = env.step(np.array([0.0], dtype=np.float32))
        assert -3.0 <= reward <= 0.0
        if terminated:
            break
    assert terminated and not truncated and info["is_success"]
    assert info["goal_distance_m"] <= env.world.goal_tolerance
    assert 2 <= info["steps"] <= 4 and info["collisions"] == 0


def test_a_seeded_env_repeats_its_episodes_and_each_episode_gets_new_noise():
    def episodes(env):
        out = []
        for _ in range(3):
            _, info = env.reset()
            poses = [env.step(np.array([0.1], dtype=np.float32))[4]["pose"] for _ in range(4)]
            out.append((info["body_seed"], poses))
        env.close()
        return out

    a, b = episodes(make_env(seed=11, max_steps=10)), episodes(make_env(seed=11, max_steps=10))
    assert a == b
    assert len({seed for seed, _ in a}) == 3 and a[0][1] != a[1][1]
    assert a[0][0] == 11  # the first episode's body noise is seeded with the env's seed


def test_info_counts_collisions_and_emergency_stops_of_the_episode(env):
    env.reset(seed=0)
    collisions = stops = 0
    for _ in range(12):  # straight down (-90 deg from the goal direction, towards the office's south wall)
        _, _, _, _, info = env.step(np.array([-0.75], dtype=np.float32))
        collisions += info["collision"]
        stops += info["emergency_stop"]
    assert info["collisions"] == collisions and info["emergency_stops"] == stops
    assert stops > 0  # the wall is met: the emergency routine stops the body
    assert math.isfinite(info["path_length_m"])


def test_the_installed_package_registers_the_env_from_any_folder(tmp_path, subprocess_env):
    """``import teseo.gym`` as installed (not the checkout on sys.path) registers the ids: the pip install works."""
    code = "import gymnasium, teseo.gym; env = gymnasium.make('teseo/OfficeCorridor-v0'); env.reset(seed=0); env.close()"
    env = {k: v for k, v in subprocess_env.items() if k != "PYTHONPATH"}
    result = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                            timeout=60, check=False)
    assert result.returncode == 0, result.stderr


def test_import_teseo_loads_neither_gymnasium_nor_matplotlib(subprocess_env):
    """The services and the command line import ``teseo``: it must stay light (the envs are ``teseo.gym``)."""
    code = "import sys, teseo, teseo.cli; print(sorted(m for m in ('gymnasium', 'matplotlib') if m in sys.modules))"
    result = subprocess.run([sys.executable, "-c", code], env=subprocess_env, capture_output=True, text=True,
                            timeout=60, check=True)
    assert result.stdout.strip() == "[]"


def test_every_bundled_world_has_an_id_and_every_spec_a_step_limit():
    from services.simulator.world import bundled_worlds
    from teseo.gym.env import DEFAULT_MAX_STEPS, env_id

    assert sorted(ENVS.values()) == bundled_worlds()
    assert env_id("office_corridor_goal2") == "teseo/OfficeCorridorGoal2-v0"
    assert all(gym.spec(name).max_episode_steps == DEFAULT_MAX_STEPS for name in ENVS)


def test_rgb_array_renders_the_world_and_changes_nothing_of_the_episode():
    drawn, plain = (gym.make("teseo/OfficeCorridor-v0", max_steps=6, render_mode=mode) for mode in ("rgb_array", None))
    first = drawn.reset(seed=4)[0]
    assert np.array_equal(first, plain.reset(seed=4)[0]) and plain.render() is None
    before = drawn.render()
    for a in (0.0, 0.3, -0.2):
        assert np.array_equal(drawn.step([a])[0], plain.step([a])[0])  # the rendering reads, never draws noise
    image = drawn.render()
    assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3 and image.shape[:2] == before.shape[:2]
    assert not np.array_equal(image, before) and len(np.unique(image.reshape(-1, 3), axis=0)) > 10  # it moved
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(drawn.unwrapped)
    drawn.close()
    plain.close()
    with pytest.raises(ValueError, match="render_mode 'ansi' is not supported"):
        TeseoNavEnv(render_mode="ansi")


def test_human_render_mode_draws_each_step_in_a_window_and_returns_nothing(monkeypatch):
    import matplotlib

    matplotlib.use("Agg")  # no display here: the window is drawn off-screen
    import matplotlib.pyplot as plt

    monkeypatch.setattr(plt, "pause", lambda interval: None)  # no need to wait between frames in a test
    env = gym.make("teseo/OfficeCorridor-v0", max_steps=3, render_mode="human")
    try:
        env.reset(seed=0)
        env.step(np.array([0.0], dtype=np.float32))
        assert env.render() is None
        fig, image = env.unwrapped._window
        assert plt.fignum_exists(fig.number) and image.get_array().shape[2] == 3
    finally:
        env.close()
    assert env.unwrapped._window is None
