"""Plots of the input coding for docs/sensing.md: ``python -m teseo.analysis.sensing_plots [OUT_DIR]``."""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib.pyplot as plt  # headless: no display falls back to Agg
import numpy as np

from services.sensing.core import SensingConfig, code_ir, code_sonar, goal_feature, goal_units


def goal_units_plot(path: Path, config: SensingConfig | None = None) -> None:
    config = config or SensingConfig()
    d = np.linspace(0.0, 16.0, 1601)
    units = np.array([goal_units(x, config) for x in d])
    fig, ax = plt.subplots(figsize=(9, 4))
    for k in range(units.shape[1]):
        ax.plot(d, units[:, k], label=f"x[{32 + k}]")
    ax.plot(d, [goal_feature(x, config) for x in d], "k--", lw=1, label=f"f = exp(-d/{config.goal_scale_m:g})")
    ax.set_xlabel("dead-reckoned distance to the goal (m)")
    ax.set_ylabel("unit response")
    ax.set_title("Coarse coding of the goal distance: 8 triangular units over f")
    ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.0, 0.5))
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def range_coding_plot(path: Path, config: SensingConfig | None = None) -> None:
    config = config or SensingConfig()
    r = np.linspace(0.0, 6.5, 651)
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(r, code_sonar(r, config), label=f"sonar: 1 - exp(-(r - 0.15)/{config.sonar_scale_m:g}), normalised")
    ax.plot(r, code_ir(np.minimum(r, config.ir_max_m), config), label="infrared: r / 0.6")
    ax.axvline(0.12, color="r", lw=0.8, ls=":", label="safety distance 0.12 m")
    ax.axvline(0.5, color="grey", lw=0.8, ls=":", label="0.5 m")
    ax.set_xlabel("range reading r (m, from the robot's surface)")
    ax.set_ylabel("coded component")
    ax.set_title("Range coding (0 = very near obstacle)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "docs/img")
    out.mkdir(parents=True, exist_ok=True)
    goal_units_plot(out / "sensing_goal_units.png")
    range_coding_plot(out / "sensing_range_coding.png")
    print(f"wrote {out}/sensing_goal_units.png, {out}/sensing_range_coding.png")
