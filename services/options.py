"""Options every service may read when it is built (from the CLI or the launcher).

Each service module exposes ``build(bus, options) -> Node``; it reads only the
fields it needs. One dataclass keeps `teseo service`, `teseo run` and the
tests in agreement about names and defaults.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Literal


@dataclass
class ServiceOptions:
    robot: str = "r1"
    world: str = "office_corridor"  # bundled world name or path to a world JSON file
    seed: int = 0
    stepping: Literal["lockstep", "realtime"] = "lockstep"
    gui: bool = False
    noise_scale: float = 1.0  # multiplies every sensor and odometry noise level of the simulator
    controller: Literal["teseo", "reflexes", "apf", "vfh"] = "teseo"
    checkpoint_dir: str | None = None  # learner: where checkpoints go (None: no checkpoints)
    resume: bool = False  # learner: continue from the last checkpoint in checkpoint_dir
    extra: dict[str, str] = field(default_factory=dict)  # free-form key=value for experiments

    def to_dict(self) -> dict:
        return asdict(self)


def options_to_argv(options: ServiceOptions) -> list[str]:
    """The flags that :func:`options_from_args` turns back into ``options`` (the launcher uses it)."""
    # --flag=VALUE, so that a value starting with "-" (a path, say) is not taken for a flag.
    argv = [f"--robot={options.robot}", f"--world={options.world}", f"--seed={options.seed}",
            f"--stepping={options.stepping}", f"--noise-scale={float(options.noise_scale)!r}",
            f"--controller={options.controller}"]
    if options.gui:
        argv.append("--gui")
    if options.checkpoint_dir is not None:
        argv.append(f"--checkpoint-dir={options.checkpoint_dir}")
    if options.resume:
        argv.append("--resume")
    argv += [f"--extra={key}={value}" for key, value in options.extra.items()]
    return argv
