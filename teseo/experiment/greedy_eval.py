"""``teseo eval``: the greedy policy of a checkpoint from random starts in the office (Fig. 5, measured).

Each episode is a trial in mode "greedy" (the learner neither learns nor grows)
from a random collision-free pose in the start's room, reset with
ResetRequest(pose=...). Reported (and written to ``eval.json``):

* ``success_rate``: the share of episodes that reached the goal;
* ``spl``: Success weighted by Path Length (Anderson et al. 2018, "On Evaluation of
  Embodied Navigation Agents"): mean over episodes of S_i * l_i / max(p_i, l_i), with
  l_i the oracle length from that start and p_i the path driven;
* ``mean_path_ratio``: mean p_i / l_i over the successful episodes.

The starts come from :mod:`teseo.analysis.free_space`, the figures from
:mod:`teseo.analysis.navigation_metrics`.
"""

from __future__ import annotations

import json
import logging
import shutil
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from teseo.analysis.free_space import sample_starts
from teseo.analysis.navigation_metrics import metrics
from teseo.analysis.plots import plot_starts
from teseo.analysis.run_folder import CHECKPOINT, RunWriter, _jsonable, create_run_dir, default_run_dir
from teseo.experiment.book import TrialSpec

log = logging.getLogger("teseo.experiment.greedy_eval")

def eval_plan(world, world_source: str, starts, *, max_steps: int, seed: int, controller: str) -> list[TrialSpec]:
    from services.simulator.core import trial_seed

    return [TrialSpec(trial=i, goal=(world.goal.x, world.goal.y), goal_tolerance_m=world.goal_tolerance,
                      max_steps=max_steps, mode="greedy", seed=trial_seed(seed, i), pose=pose, phase="eval",
                      world_name=world.name, oracle_length_m=length, controller=controller)
            for i, (pose, length) in enumerate(starts, 1)]


def resolve_checkpoint(path: str | Path) -> Path:
    """A checkpoint file from a file, a checkpoint folder or a run folder."""
    from services.learner.checkpoint import LATEST

    path = Path(path)
    for candidate in (path, path / LATEST, path / CHECKPOINT / LATEST):
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f"no learner checkpoint at {path} (nor {path / LATEST}, {path / CHECKPOINT / LATEST})")


def evaluate(checkpoint: str | Path, *, starts: int = 20, world: str = "office_corridor", seed: int = 0,
             max_steps: int = 400, inproc: bool = False, out: str | Path | None = None, runs_dir: str = "runs",
             options=None, quiet: bool = False, plots: bool = True) -> dict:
    """Run the greedy policy of ``checkpoint`` from ``starts`` random starts; returns (and writes) eval.json."""
    from services.options import ServiceOptions
    from services.simulator.world import load_world
    from teseo.experiment.plan import ExperimentConfig, Progress, execute, run_config_record

    source = resolve_checkpoint(checkpoint)
    w = load_world(world)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0xE7A1]))
    sampled = sample_starts(w, starts, rng)
    folder = create_run_dir(Path(out) if out else default_run_dir(runs_dir, f"eval-{w.name}-s{seed}"))
    # The learner resumes from a copy: the original is never touched, whatever the learner does.
    (folder / CHECKPOINT).mkdir()
    shutil.copy2(source, folder / CHECKPOINT / "learner.ckpt")
    opts = replace(options or ServiceOptions(), world=world, seed=seed, controller="teseo",
                   checkpoint_dir=str(folder / CHECKPOINT), resume=True)
    config = ExperimentConfig(options=opts, trials=starts, max_steps=max_steps, out=str(folder), inproc=inproc,
                              mode="greedy", plots=plots)
    plan = eval_plan(w, world, sampled, max_steps=max_steps, seed=seed, controller="teseo")
    t0 = time.monotonic()
    with RunWriter(folder) as writer:
        record = run_config_record(config, plan, folder)
        record["checkpoint"] = str(source)
        writer.write_config(record)
        result = execute(config, plan, writer, Progress(len(plan), quiet=quiet, out=sys.stderr))
    report = {"checkpoint": str(source), "world": w.name, "seed": seed, "starts": starts, "max_steps": max_steps,
              "inproc": inproc, "out": str(folder), **metrics(result.trials),
              "wall_s": time.monotonic() - t0,
              "episodes": [{k: e[k] for k in ("trial", "start", "reached", "reason", "steps", "path_length_m",
                                              "oracle_length_m", "path_ratio", "collisions", "emergency_stops",
                                              "reflex_steps")} for e in result.trials]}
    (folder / "eval.json").write_text(json.dumps(_jsonable(report), indent=1) + "\n")
    if plots:
        try:
            plot_starts(folder, w, result.trials)
        except Exception:
            log.exception("plotting the starts failed")
    return report
