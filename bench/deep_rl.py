"""Deep-RL baseline: stable-baselines3 PPO and SAC on TESEO's task (``teseo/OfficeCorridor-v0``).

    nice -n 19 .venv/bin/python bench/deep_rl.py --algos ppo,sac --seeds 0,1,2 --steps 100000 \\
        [--teseo-path M] [--json out.json]

Needs the optional ``[baselines]`` extra (stable-baselines3, a CPU build of torch); not run in CI.

Every training episode is one trial of the same fixed task as ``teseo run``: the world's start,
its goal, 400 steps at most, the same body, sensing, safety and reinforcement z (teseo/gym/env.py).
An episode *succeeds* when it reaches the goal with a true path <= ``--path-factor`` (1.1) x the
reference path: TESEO's learned path length (``--teseo-path``; default the world's oracle path,
9.70 m in office_corridor, so the bar is 10.67 m). The number reported per seed is the number of
training episodes until the success rate over the last 20 episodes is >= 90 % (the first episode
at which 18 of the last 20 succeeded), or "not reached" within ``--steps`` env steps. Training stops
there. PPO and SAC use stable-baselines3's default hyper-parameters (MlpPolicy), torch on one thread.
The episodes are the learners' own training episodes (stochastic policy), as TESEO's trials are its
learning trials. At the end, ``--eval-episodes`` episodes of the deterministic policy are run too.
"closest m" is the smallest goal distance any episode reached (the start is 8.81 m from the goal),
"last20 closest" its mean over the last 20 episodes: how far towards the goal the policy gets.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from collections import deque
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import gymnasium as gym
import numpy as np

WINDOW = 20  # episodes in the success-rate window
TARGET_RATE = 0.9


class EpisodeLog(gym.Wrapper):
    """Records every finished episode (reached, path, steps, collisions) and tracks the success window."""

    def __init__(self, env: gym.Env, path_bar_m: float):
        super().__init__(env)
        self.path_bar_m = path_bar_m
        self.episodes: list[dict] = []
        self.window: deque[bool] = deque(maxlen=WINDOW)
        self.steps = 0
        self.reached_at: int | None = None  # episode count when the criterion was first met
        self.reached_at_steps: int | None = None
        self._closest = math.inf  # the episode's smallest goal distance so far

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._closest = info["goal_distance_m"]
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.steps += 1
        self._closest = min(self._closest, info["goal_distance_m"])
        if terminated or truncated:
            ok = bool(terminated) and info["path_length_m"] <= self.path_bar_m
            self.episodes.append({"reached": bool(terminated), "success": ok, "steps": info["steps"],
                                  "path_m": info["path_length_m"], "collisions": info["collisions"],
                                  "closest_m": self._closest})
            self.window.append(ok)
            if self.reached_at is None and len(self.window) == WINDOW and \
                    sum(self.window) >= math.ceil(TARGET_RATE * WINDOW):
                self.reached_at, self.reached_at_steps = len(self.episodes), self.steps
        return obs, reward, terminated, truncated, info


def _stop_callback(log: EpisodeLog):
    from stable_baselines3.common.callbacks import BaseCallback

    class StopAtCriterion(BaseCallback):
        def _on_step(self) -> bool:
            return log.reached_at is None

    return StopAtCriterion()


def evaluate(model, world: str, max_steps: int, noise_scale: float, seed: int, episodes: int,
             path_bar_m: float) -> dict:
    from teseo.gym.env import make_env

    env = make_env(world, max_steps=max_steps, noise_scale=noise_scale, seed=10_000 + seed)
    reached, ok, paths = 0, 0, []
    try:
        for _ in range(episodes):
            obs, _ = env.reset()
            done = False
            while not done:
                action, _ = model.predict(obs, deterministic=True)
                obs, _, terminated, truncated, info = env.step(action)
                done = terminated or truncated
            reached += terminated
            ok += bool(terminated) and info["path_length_m"] <= path_bar_m
            if terminated:
                paths.append(info["path_length_m"])
    finally:
        env.close()
    return {"episodes": episodes, "reached": reached, "success": ok,
            "mean_path_m": statistics.fmean(paths) if paths else None}


def train(algo: str, seed: int, steps: int, world: str, max_steps: int, noise_scale: float, path_bar_m: float,
          eval_episodes: int) -> dict:
    import torch
    from stable_baselines3 import PPO, SAC

    from teseo.gym.env import make_env

    torch.set_num_threads(1)
    env = EpisodeLog(make_env(world, max_steps=max_steps, noise_scale=noise_scale, seed=seed), path_bar_m)
    cls = {"ppo": PPO, "sac": SAC}[algo]
    model = cls("MlpPolicy", env, seed=seed, verbose=0, device="cpu")
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, callback=_stop_callback(env))
    wall = time.perf_counter() - t0
    eps = env.episodes
    reached = [e for e in eps if e["reached"]]
    last = eps[-WINDOW:]
    result = {"algo": algo, "seed": seed, "budget_steps": steps, "env_steps": env.steps, "episodes": len(eps),
              "episodes_to_criterion": env.reached_at, "steps_to_criterion": env.reached_at_steps,
              "first_goal_episode": next((i + 1 for i, e in enumerate(eps) if e["reached"]), None),
              "goals": len(reached), "best_path_m": min((e["path_m"] for e in reached), default=None),
              "last20_success": sum(e["success"] for e in last) / len(last) if last else None,
              "last20_reached": sum(e["reached"] for e in last) / len(last) if last else None,
              "last20_mean_path_m": statistics.fmean([e["path_m"] for e in last if e["reached"]])
              if any(e["reached"] for e in last) else None,
              "closest_m": min((e["closest_m"] for e in eps), default=None),
              "last20_closest_m": statistics.fmean([e["closest_m"] for e in last]) if last else None,
              "collisions": sum(e["collisions"] for e in eps), "wall_s": wall,
              "steps_per_s": env.steps / wall if wall else None}
    if eval_episodes:
        result["greedy"] = evaluate(model, world, max_steps, noise_scale, seed, eval_episodes, path_bar_m)
    env.close()
    return result


def _fmt(value, spec: str = "") -> str:
    if value is None:
        return "-"
    return format(value, spec)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algos", default="ppo,sac", help="comma-separated: ppo, sac (default ppo,sac)")
    parser.add_argument("--seeds", default="0,1,2", help="comma-separated seeds (default 0,1,2)")
    parser.add_argument("--steps", type=int, default=100_000, help="env-step budget per seed (default 100000)")
    parser.add_argument("--world", default="office_corridor")
    parser.add_argument("--max-steps", type=int, default=400, help="episode step limit (default 400)")
    parser.add_argument("--noise-scale", type=float, default=1.0)
    parser.add_argument("--teseo-path", type=float, default=None, metavar="M",
                        help="TESEO's learned path length in metres (default: the world's oracle path)")
    parser.add_argument("--path-factor", type=float, default=1.1, help="success: path <= factor x reference")
    parser.add_argument("--eval-episodes", type=int, default=10, help="greedy episodes after training (default 10)")
    parser.add_argument("--json", default=None, metavar="FILE", help="also write every result as JSON")
    args = parser.parse_args(argv)

    from services.simulator.oracle import oracle_length_m
    from services.simulator.world import load_world

    oracle = oracle_length_m(load_world(args.world))
    reference = args.teseo_path if args.teseo_path is not None else oracle
    bar = args.path_factor * reference
    print(f"world {args.world}: oracle {oracle:.2f} m, reference path {reference:.2f} m "
          f"({'TESEO' if args.teseo_path is not None else 'oracle'}), success = goal with path <= {bar:.2f} m; "
          f"criterion: >= {TARGET_RATE:.0%} of the last {WINDOW} episodes; budget {args.steps} env steps per seed, "
          f"episodes of at most {args.max_steps} steps", flush=True)
    header = (f"{'algo':<4} {'seed':>4} {'episodes to 90%':>16} {'steps to 90%':>12} {'episodes':>8} {'env steps':>9} "
              f"{'1st goal':>8} {'goals':>5} {'best m':>6} {'last20 ok':>9} {'last20 goal':>11} "
              f"{'closest m':>9} {'last20 closest':>14} {'greedy ok':>9} {'steps/s':>7}")
    results = []
    for algo in args.algos.split(","):
        for seed in (int(s) for s in args.seeds.split(",")):
            r = train(algo, seed, args.steps, args.world, args.max_steps, args.noise_scale, bar, args.eval_episodes)
            results.append(r)
            g = r.get("greedy")
            print(header if len(results) == 1 else "", end="\n" if len(results) == 1 else "")
            print(f"{algo:<4} {seed:>4} {_fmt(r['episodes_to_criterion']) if r['episodes_to_criterion'] else 'not reached':>16} "
                  f"{_fmt(r['steps_to_criterion']):>12} {r['episodes']:>8} {r['env_steps']:>9} "
                  f"{_fmt(r['first_goal_episode']):>8} {r['goals']:>5} {_fmt(r['best_path_m'], '.2f'):>6} "
                  f"{_fmt(r['last20_success'], '.0%'):>9} {_fmt(r['last20_reached'], '.0%'):>11} "
                  f"{_fmt(r['closest_m'], '.2f'):>9} {_fmt(r['last20_closest_m'], '.2f'):>14} "
                  f"{(str(g['success']) + '/' + str(g['episodes'])) if g else '-':>9} {r['steps_per_s']:>7.0f}",
                  flush=True)
    print()
    for algo in args.algos.split(","):
        rows = [r for r in results if r["algo"] == algo]
        hit = [r["episodes_to_criterion"] for r in rows if r["episodes_to_criterion"]]
        print(f"{algo}: criterion met in {len(hit)}/{len(rows)} seeds"
              + (f", episodes {sorted(hit)} (median {statistics.median(hit):g})" if hit else
                 f" within {args.steps} env steps"), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps({"args": vars(args), "oracle_m": oracle, "path_bar_m": bar,
                                               "results": results}, indent=1, default=float) + "\n")
    return 0


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    sys.exit(main())
