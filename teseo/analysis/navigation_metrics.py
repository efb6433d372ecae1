"""Success weighted by Path Length and the other figures of ``teseo eval`` (``eval.json``).

* ``success_rate``: the share of episodes that reached the goal;
* ``spl``: Success weighted by Path Length (Anderson et al. 2018, "On Evaluation of
  Embodied Navigation Agents"): mean over episodes of S_i * l_i / max(p_i, l_i), with
  l_i the oracle length from that start and p_i the path driven;
* ``mean_path_ratio``: mean p_i / l_i over the successful episodes.
"""

from __future__ import annotations

import numpy as np


def spl(episodes: list[dict]) -> float:
    """Anderson et al. 2018: mean of S_i * l_i / max(p_i, l_i)."""
    if not episodes:
        return float("nan")
    return float(np.mean([(e["oracle_length_m"] / max(e["path_length_m"], e["oracle_length_m"]))
                          if e["reached"] else 0.0 for e in episodes]))


def metrics(episodes: list[dict]) -> dict:
    ok = [e for e in episodes if e["reached"]]
    ratios = [e["path_length_m"] / e["oracle_length_m"] for e in ok]
    return {"n_episodes": len(episodes), "successes": len(ok),
            "success_rate": len(ok) / len(episodes) if episodes else float("nan"),
            "spl": spl(episodes),
            "mean_path_ratio": float(np.mean(ratios)) if ratios else None,
            "median_path_ratio": float(np.median(ratios)) if ratios else None,
            "collisions": sum(e["collisions"] for e in episodes),
            "mean_steps": float(np.mean([e["steps"] for e in episodes])) if episodes else None}


# -- running -------------------------------------------------------------------------------------------------
