"""``teseo run --config-file``: TOML flags, flags that win over the file, and a run repeated from its config.json."""

from __future__ import annotations

import json

import pytest

from teseo.cli import build_parser, main
from teseo.experiment.runfile import RunFileError, file_argv

RUN_TOML = """
trials = 2
max-steps = 12
seed = 3
inproc = true
no_plots = true
phases = [1, 0, 1]
[extra]
"learner.borrow_margin" = 2
"sim.ir_noise" = 0.02
"""


def _run_parser():
    return build_parser()._subparsers._group_actions[0].choices["run"]


def test_a_file_is_the_flags_it_names_and_the_command_line_wins(tmp_path):
    assert file_argv({"max_steps": 12, "inproc": True, "gui": False, "phases": [1, 0, 1],
                      "extra": {"sim.ir_noise": 0.02, "learner.self_transition": "learn"}}, _run_parser()) == \
        ["--max-steps=12", "--inproc", "--phases=1,0,1", "--extra=sim.ir_noise=0.02",
         "--extra=learner.self_transition=learn"]
    (tmp_path / "run.toml").write_text(RUN_TOML)
    from teseo.cli import _with_config_file

    argv = ["--log-level", "ERROR", "run", "--config-file", str(tmp_path / "run.toml"), "--seed", "5",
            "--extra", "sim.ir_noise=0"]
    args = build_parser().parse_args(_with_config_file(build_parser().parse_args(argv), argv))
    assert (args.trials, args.max_steps, args.seed, args.inproc, args.no_plots, args.phases) == \
        (2, 12, 5, True, True, (1, 0, 1))
    assert dict(args.extra) == {"learner.borrow_margin": "2", "sim.ir_noise": "0"}


@pytest.mark.parametrize("text, message", [
    ("trails = 3", "unknown key 'trails'; did you mean trials?"),
    ("inproc = 1", "inproc is a switch: true or false, not 1"),
    ("trials = 0", "argument --trials: 0 is not a positive integer"),
    ("trials = ", "not TOML"),
    ('[extra]\n"learner.epsilon" = -3', "learner setting 'learner.epsilon' needs"),
])
def test_a_bad_file_exits_2_in_one_line_before_any_folder_is_made(text, message, tmp_path, capsys):
    (tmp_path / "run.toml").write_text(text)
    out = tmp_path / "out"
    try:
        code = main(["run", "--config-file", str(tmp_path / "run.toml"), "--out", str(out)])
    except SystemExit as exc:  # argparse's usage errors
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and message in err and not out.exists(), err
    assert "Traceback" not in err


def test_an_unknown_key_is_refused_even_without_a_guess():
    with pytest.raises(RunFileError, match=r"unknown key 'zzz'; keys: .*max-steps"):
        file_argv({"zzz": 1}, _run_parser())


@pytest.mark.slow
def test_a_run_repeats_exactly_from_its_config_json(tmp_path, capsys):
    (tmp_path / "run.toml").write_text(RUN_TOML)
    first, again = tmp_path / "first", tmp_path / "again"
    assert main(["--log-level", "WARNING", "run", "--config-file", str(tmp_path / "run.toml"),
                 "--out", str(first)]) == 0
    assert main(["--log-level", "WARNING", "run", "--config-file", str(first / "config.json"),
                 "--out", str(again)]) == 0

    def trials(folder):
        return [{k: v for k, v in json.loads(line).items() if "wall" not in k}
                for line in (folder / "trials.jsonl").read_text().splitlines()]

    assert len(trials(first)) == 2 and trials(first) == trials(again)
    configs = [json.loads((f / "config.json").read_text())["config"] for f in (first, again)]
    for config in configs:  # each run keeps its own folder and checkpoints
        config.pop("out")
        config["options"].pop("checkpoint_dir")
    assert configs[0] == configs[1]
