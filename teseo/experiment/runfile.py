"""``teseo run --config-file FILE``: a run's flags from a TOML file, or from a run folder's ``config.json``.

A TOML file has the flags' names as keys (``max-steps`` or ``max_steps``) and their values as TOML values::

    trials = 10
    seed = 3
    inproc = true
    services = ["simulator", "sensing", "safety", "evaluator", "learner"]
    phases = [5, 3, 3]

    [extra]                       # --extra KEY=VALUE, one per entry
    "learner.borrow_margin" = 0
    "sim.ir_noise" = 0.02

The file becomes flags placed before the command line's own (:func:`file_argv`), so argparse checks the
values exactly as it checks typed ones, and a flag given on the command line wins (for ``--extra``, per
key). A ``config.json`` that ``teseo run`` wrote is read as the flags of that run (:func:`flags_of_run`),
less its output folder and checkpoint folder, so ``teseo run --config-file OLD/config.json --out NEW``
repeats the run exactly.
"""

from __future__ import annotations

import argparse
import difflib
import json
import tomllib
from pathlib import Path
from typing import Any


class RunFileError(ValueError):
    """A configuration file that cannot be read, or a key or value that no flag takes."""


def load(path: str | Path) -> dict[str, Any]:
    """The flags in ``path`` as ``{flag name: value}`` (TOML, or a run folder's config.json)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise RunFileError(f"cannot read {path}: {exc.strerror}") from None
    if path.suffix == ".json":
        try:
            return flags_of_run(json.loads(text))
        except json.JSONDecodeError as exc:
            raise RunFileError(f"{path}: not JSON ({exc})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise RunFileError(f"{path}: not TOML ({exc})") from None


def flags_of_run(record: dict) -> dict[str, Any]:
    """The flags of the run that wrote ``record`` (``config.json``: ``{"config": ExperimentConfig.to_dict()}``)."""
    from teseo.experiment.plan import ExperimentConfig

    if not isinstance(record.get("config"), dict) or "options" not in record["config"]:
        raise RunFileError("not a run's config.json (no config.options)")
    config, defaults = dict(record["config"]), ExperimentConfig()
    options = dict(config.pop("options"))
    out = config.get("out")
    checkpoint = options.pop("checkpoint_dir", None)
    flags: dict[str, Any] = {key: options[key] for key in ("robot", "world", "seed", "stepping", "gui",
                                                           "noise_scale", "controller", "resume") if key in options}
    # The old run's own checkpoint folder stays with it; one elsewhere is the user's choice.
    if checkpoint is not None and not (out and Path(checkpoint).is_relative_to(Path(out))):
        flags["checkpoint_dir"] = checkpoint
    flags["extra"] = dict(options.get("extra", {}))
    for key in ("trials", "max_steps", "inproc", "scenario", "phases", "port", "services", "record",
                "record_json"):
        if config.get(key) is not None:
            flags[key] = config[key]
    flags.update({"no_plots": not config.get("plots", True), "no_respawn": not config.get("respawn", True),
                  "config": config.get("profile", defaults.profile),
                  "alive_timeout": config.get("alive_timeout_s", defaults.alive_timeout_s)})
    if "runner" in config:
        flags["stall_timeout"] = config["runner"].get("stall_timeout_s", defaults.runner.stall_timeout_s)
    for key in ("mode", "obstacle_world", "goal_world", "runs_dir"):  # no flag sets them
        if config.get(key, getattr(defaults, key)) != getattr(defaults, key):
            raise RunFileError(f"{key} = {config[key]!r} has no teseo run flag; run it from Python "
                               "(teseo.experiment.plan.run)")
    return flags


def _options(parser: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    return {opt: action for action in parser._actions for opt in action.option_strings if opt.startswith("--")}


def file_argv(flags: dict[str, Any], parser: argparse.ArgumentParser) -> list[str]:
    """``{"max_steps": 50, "inproc": True, "extra": {"sim.ir_noise": 0}}`` -> ``["--max-steps=50", "--inproc",
    "--extra=sim.ir_noise=0"]`` for ``parser`` (the run subcommand's); a key no flag has is a RunFileError
    naming the nearest flags."""
    known = _options(parser)
    argv: list[str] = []
    for key, value in flags.items():
        option = "--" + key.replace("_", "-")
        action = known.get(option)
        if action is None or option in ("--config-file", "--help", "--log-level"):
            names = sorted(o[2:] for o in known if o not in ("--help", "--config-file"))
            close = difflib.get_close_matches(key.replace("_", "-"), names, n=3, cutoff=0.6)
            hint = f"did you mean {' or '.join(close)}? " if close else ""
            raise RunFileError(f"unknown key {key!r}; {hint}keys: {', '.join(names)}")
        if action.nargs == 0:  # a switch: true gives it, false leaves it out
            if not isinstance(value, bool):
                raise RunFileError(f"{key} is a switch: true or false, not {value!r}")
            argv += [option] if value else []
        elif isinstance(action, argparse._AppendAction):  # --extra: a table or a list of KEY=VALUE
            entries = value.items() if isinstance(value, dict) else [str(v).partition("=")[::2] for v in value]
            argv += [f"{option}={k}={v if isinstance(v, str) else json.dumps(v)}" for k, v in entries]
        elif isinstance(value, list):  # --services a,b / --phases n,m,k
            argv.append(f"{option}={','.join(map(str, value))}")
        elif isinstance(value, (dict, bool)):
            raise RunFileError(f"{key} takes one value, not {value!r}")
        else:
            argv.append(f"{option}={value}")
    return argv
