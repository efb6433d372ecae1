"""TESEO's navigation task as Gymnasium environments: ``import teseo.gym`` registers one id per bundled world.

    import gymnasium, teseo.gym
    env = gymnasium.make("teseo/OfficeCorridor-v0")
    env = gymnasium.make("teseo.gym:teseo/OfficeCorridor-v0")  # the same, without the import

Kept apart from ``import teseo`` so that the services and the command line never load gymnasium.
The environment itself is :mod:`teseo.gym.env`.
"""

from teseo.gym.env import ENVS, TeseoNavEnv, env_id, make_env, register_envs

__all__ = ["ENVS", "TeseoNavEnv", "env_id", "make_env", "register_envs"]
