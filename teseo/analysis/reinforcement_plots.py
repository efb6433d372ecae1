"""Plot of z against clearance for docs/evaluator.md: ``python -m teseo.analysis.reinforcement_plots [OUT_DIR]``."""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib.pyplot as plt  # headless: no display falls back to Agg
import numpy as np

from schemas import Header, Pose2D, StepReport
from services.evaluator.core import EvaluatorConfig, reinforcement


def _report(clearance: float, kind: str) -> StepReport:
    stopped = kind == "stopped"
    return StepReport(header=Header(robot="r1", trial=0, step=0), travelled_m=0.10 if stopped else 0.254,
                      commanded_m=0.254, clearance_m=clearance, collision=kind == "collision", stopped=stopped,
                      retracted_m=0.10 if stopped else 0.0, substeps=5, odom=Pose2D(x=0.0, y=0.0, theta_deg=0.0))


def z_plot(path: Path, config: EvaluatorConfig | None = None) -> None:
    config = config or EvaluatorConfig()
    c = np.linspace(0.0, 2.5, 501)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for kind, style in (("free", "-"), ("stopped", "--"), ("collision", ":")):
        label = {"free": "free step (0.254 m)", "stopped": "stopped: 0.10 m driven, 0.10 m retracted",
                 "collision": "collision"}[kind]
        ax.plot(c, [reinforcement(_report(x, kind), config)[0] for x in c], style, lw=2, label=label)
    ax.axvline(config.knee_m, color="grey", lw=0.8, ls=":")
    ax.axvline(0.12, color="r", lw=0.8, ls=":", label="safety distance 0.12 m")
    ax.set_xlabel("step clearance (m): shortest range any sensor measured during the step")
    ax.set_ylabel("z")
    ax.set_ylim(-3.1, 0.05)
    ax.set_title("Reinforcement z against clearance")
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "docs/img")
    out.mkdir(parents=True, exist_ok=True)
    z_plot(out / "evaluator_z.png")
    print(f"wrote {out}/evaluator_z.png")
