"""The ``teseo`` command: help without any service installed, argument errors, delegation, the registry."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import types
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from schemas.base import ROBOT_ID_PATTERN
from services.options import ServiceOptions, options_to_argv
from services.registry import SERVICE_NAMES, UnknownServiceError, build_service, builder_path, parse_service
from teseo.cli import build_parser, main
from teseo.commands.common import options_from_args

ROOT = Path(__file__).resolve().parent.parent

# Run the CLI with every service package, the controllers, zenoh and pybullet made unimportable.
_BLOCKED_HELP = """
import sys
from importlib.abc import MetaPathFinder
BLOCKED = ("zenoh", "pybullet", "services.simulator", "services.sensing", "services.safety",
           "services.evaluator", "services.learner", "services.controllers", "teseo.experiment.plan")
class Block(MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if any(name == b or name.startswith(b + ".") for b in BLOCKED):
            raise ImportError(f"blocked: {name}")
sys.meta_path.insert(0, Block())
from teseo.cli import main
try:
    main(sys.argv[1:])
except SystemExit as exc:
    sys.exit(exc.code)
"""


@pytest.mark.parametrize("argv", [["--help"], ["run", "--help"], ["service", "--help"], ["router", "--help"],
                                  ["worlds", "--help"], ["oracle", "--help"]], ids=" ".join)
def test_help_works_without_any_service_module_or_zenoh(argv, subprocess_env):
    result = subprocess.run([sys.executable, "-c", _BLOCKED_HELP, *argv], env=subprocess_env, cwd=ROOT,
                            capture_output=True, text=True, timeout=30, check=False)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage: teseo")


def test_python_dash_m_teseo_is_the_command(subprocess_env):
    result = subprocess.run([sys.executable, "-m", "teseo", "--help"], env=subprocess_env, cwd=ROOT,
                            capture_output=True, text=True, timeout=30, check=False)
    assert result.returncode == 0 and "service" in result.stdout and "run" in result.stdout


def test_run_help_lists_the_main_job_flags(capsys):
    with pytest.raises(SystemExit) as info:
        main(["run", "--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    for flag in ("--world", "--trials", "--seed", "--out", "--inproc", "--controller", "--gui", "--max-steps",
                 "--noise-scale"):
        assert flag in out


def test_service_help_lists_its_flags(capsys):
    with pytest.raises(SystemExit):
        main(["service", "--help"])
    out = capsys.readouterr().out
    for flag in ("--robot", "--config", "--connect", "--listen", "--world", "--seed", "--stepping", "--gui",
                 "--noise-scale", "--controller", "--checkpoint-dir", "--resume"):
        assert flag in out


def _error(argv, capsys) -> str:
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    return capsys.readouterr().err


@pytest.mark.parametrize(("argv", "message"), [
    ([], "required: COMMAND"),
    (["fly"], "invalid choice: 'fly'"),
    (["service"], "NAME"),
    (["service", "sensing"], "--robot"),
    (["service", "sensing", "--robot", "r/1"], "not a robot id"),
    (["service", "sensing", "--robot", "r1", "--stepping", "fast"], "invalid choice: 'fast'"),
    (["service", "learner", "--robot", "r1", "--controller", "dwa"], "invalid choice: 'dwa'"),
    (["service", "sensing", "--robot", "r1", "--seed", "-1"], "is negative"),
    (["service", "simulator", "--robot", "r1", "--noise-scale", "nan"], "not a finite number"),
    (["service", "simulator", "--robot", "r1", "--extra", "novalue"], "not KEY=VALUE"),
    (["service", "simulator", "--robot", "r1", "--mode", "broker"], "invalid choice: 'broker'"),
    (["run", "--trials", "0"], "not a positive integer"),
    (["run", "--max-steps", "x"], "argument --max-steps: 'x' is not an integer"),
    (["run", "--seed", "abc"], "argument --seed: 'abc' is not an integer"),
    (["run", "--phases", "a,b"], "argument --phases: 'a,b' is not three trial counts"),
    (["run", "--phases", "1,2"], "is not three trial counts"),
    (["run", "--services", "foo"], "argument --services: unknown service 'foo'; valid services: simulator"),
    (["run", "--services", "sensing,body=nomodule"], "bad service spec 'body=nomodule'"),
    (["run", "--stall-timeout", "soon"], "'soon' is not a number"),
    (["router", "--port", "70000"], "not a TCP port"),
    (["oracle"], "--world"),
], ids=lambda v: " ".join(v) if isinstance(v, list) else "")
def test_bad_arguments_are_usage_errors(argv, message, capsys):
    assert message in _error(argv, capsys)


def test_unknown_service_is_an_error_listing_the_valid_names(capsys):
    err = _error(["service", "planner", "--robot", "r1"], capsys)
    assert "unknown service 'planner'" in err
    assert "simulator, sensing, safety, evaluator, learner" in err


def test_unknown_service_in_run_is_an_error_before_anything_starts(capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "teseo.experiment.plan", None)  # force the bring-up fallback
    err = _error(["run", "--services", "sensing,planner"], capsys)
    assert "unknown service 'planner'" in err


_OPTIONS = st.builds(
    ServiceOptions,
    robot=st.from_regex(ROBOT_ID_PATTERN, fullmatch=True),
    world=st.sampled_from(["office_corridor", "worlds/my world.json", "-dash-first"]),
    seed=st.integers(min_value=0, max_value=2**63 - 1),
    stepping=st.sampled_from(["lockstep", "realtime"]),
    gui=st.booleans(),
    noise_scale=st.floats(min_value=0.0, max_value=100.0),
    controller=st.sampled_from(["teseo", "reflexes", "apf", "vfh"]),
    checkpoint_dir=st.none() | st.sampled_from(["ckpt", "/tmp/run 1/ckpt"]),
    resume=st.booleans(),
    extra=st.dictionaries(st.from_regex(r"[a-z_]{1,8}", fullmatch=True), st.text(max_size=8).filter(
        lambda v: "\x00" not in v), max_size=3),
)


def test_the_cli_checks_robot_ids_as_the_schemas_do():
    from teseo.commands.common import ROBOT_ID as _ROBOT_ID
    assert _ROBOT_ID.pattern == ROBOT_ID_PATTERN
    assert re.match(ROBOT_ID_PATTERN, "--") is None  # argparse would read --robot=-- as no value at all
    for bad in ("-r1", "", "r/1", "x" * 33):
        assert re.match(ROBOT_ID_PATTERN, bad) is None
        with pytest.raises(SystemExit):
            build_parser().parse_args(["service", "sensing", f"--robot={bad}"])


@settings(max_examples=60, deadline=None)
@given(options=_OPTIONS)
def test_options_survive_the_trip_through_command_line_flags(options):
    """What System passes to each service process is exactly what the service then runs with."""
    parser = build_parser()
    args = parser.parse_args(["service", "sensing", *options_to_argv(options)])
    assert options_from_args(args) == options


def test_run_calls_the_experiment_when_it_exists(monkeypatch):
    seen = []
    monkeypatch.setattr("teseo.commands.run.run_experiment", lambda args: seen.append(args) or 3)
    assert main(["run", "--trials", "2", "--world", "w.json", "--inproc", "--controller", "apf"]) == 3
    (args,) = seen
    assert (args.trials, args.world, args.inproc, args.controller, args.max_steps) == (2, "w.json", True, "apf", None)
    assert options_from_args(args).controller == "apf"


def test_run_without_experiment_brings_the_services_up_and_stops_them(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "teseo.experiment.plan", None)
    code = main(["run", "--inproc", "--robot", "r3",
                 "--services", "echo=test_processes:build_echo,other=test_processes:build_echo"])
    out = capsys.readouterr().out
    assert code == 0
    assert "robot r3: in-process" in out
    assert [line.split()[:2] for line in out.splitlines()[1:3]] == [["echo", "up"], ["other", "up"]]
    assert out.rstrip().endswith("stopped")


def test_run_in_separate_processes_reports_each_pid(subprocess_env):
    env = dict(subprocess_env)
    env["PYTHONPATH"] = f"{ROOT / 'tests'}:{env['PYTHONPATH']}"
    blocker = "import sys; sys.modules['teseo.experiment.plan'] = None\nfrom teseo.cli import main\nsys.exit(main())"
    result = subprocess.run([sys.executable, "-c", blocker, "run", "--no-respawn",
                             "--services", "echo=test_processes:build_echo"], env=env, cwd=ROOT,
                            capture_output=True, text=True, timeout=60, check=False)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0].startswith("robot r1: router on tcp/127.0.0.1:")
    assert lines[1].split()[:3] == ["echo", "up", "pid"]
    assert lines[-1] == "stopped"


def test_run_reports_a_service_that_cannot_start(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "teseo.experiment.plan", None)
    assert main(["run", "--inproc", "--services", "simulator=no_such_module:build"]) == 1
    assert "no_such_module is not available" in capsys.readouterr().err


def test_worlds_and_oracle_delegate_to_the_simulator_and_print_json(monkeypatch, capsys):
    fake = types.ModuleType("services.simulator.listing")
    fake.worlds_main = lambda: [{"name": "office_corridor"}]
    fake.oracle_main = lambda world: {"world": world, "length_m": 12.5}
    monkeypatch.setitem(sys.modules, "services.simulator.listing", fake)
    assert main(["worlds", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == [{"name": "office_corridor"}]
    assert main(["oracle", "--world", "office_corridor", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"world": "office_corridor", "length_m": 12.5}
    assert main(["oracle", "--world", "office_corridor"]) == 0  # a person gets a table
    assert capsys.readouterr().out.splitlines() == ["world     office_corridor", "length_m  12.500"]


# -- the registry ----------------------------------------------------------------------------------------------
def test_registry_knows_the_five_services():
    assert SERVICE_NAMES == ("simulator", "sensing", "safety", "evaluator", "learner")
    assert [parse_service(name) for name in SERVICE_NAMES] == [(name, None) for name in SERVICE_NAMES]


def test_learner_is_a_baseline_controller_unless_the_controller_is_teseo():
    assert builder_path("learner", ServiceOptions(controller="teseo")) == "services.learner.node:build"
    for controller in ("reflexes", "apf", "vfh"):
        assert builder_path("learner", ServiceOptions(controller=controller)) == "services.controllers.node:build"
    assert builder_path("sensing", ServiceOptions(controller="apf")) == "services.sensing.node:build"


def test_a_service_can_be_given_as_name_and_builder():
    assert parse_service("simulator=bridge.nomad:build") == ("simulator", "bridge.nomad:build")
    assert builder_path("body=my.mod:make", ServiceOptions()) == "my.mod:make"
    for bad in ("x=nomodule", "=m:f", "x=m:", "x=:f"):
        with pytest.raises(UnknownServiceError, match="expected NAME=module.path:callable"):
            parse_service(bad)


def test_unknown_service_name_error_lists_the_valid_names():
    with pytest.raises(UnknownServiceError, match="valid services: simulator, sensing, safety, evaluator, learner"):
        build_service("navigator", bus=None, options=ServiceOptions())


def test_builder_that_does_not_exist_is_a_clear_error():
    with pytest.raises(UnknownServiceError, match="has no nothing_here"):
        build_service("x=services.registry:nothing_here", bus=None, options=ServiceOptions())


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_signal_to_teseo_run_stops_every_service_process(sig, subprocess_env):
    """`teseo run` blocked waiting for a service that never comes up; a signal stops it and all its children."""
    env = dict(subprocess_env)
    env["PYTHONPATH"] = f"{ROOT / 'tests'}:{env['PYTHONPATH']}"
    # Ctrl-C's handler, even when this test runs in a background job (which starts with SIGINT ignored, and
    # Python then leaves it ignored)
    blocker = ("import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler)\n"
               "sys.modules['teseo.experiment.plan'] = None\nfrom teseo.cli import main\nsys.exit(main())")
    proc = subprocess.Popen([sys.executable, "-c", blocker, "run", "--alive-timeout", "120", "--services",
                             "echo=test_processes:build_echo,mute=test_processes:build_mute"],
                            env=env, cwd=ROOT, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    pids: dict[str, int] = {}
    up: set[str] = set()
    try:
        for line in proc.stderr:  # wait until both services are running, from the logs
            if started := re.search(r"child (\w+) started \(pid (\d+)\)", line):
                pids[started[1]] = int(started[2])
            if service_up := re.search(r"service (\w+) up for robot", line):
                up.add(service_up[1])
            if up == {"echo", "mute"}:
                break
        assert sorted(pids) == ["echo", "mute"]
        proc.send_signal(sig)
        rest = proc.stderr.read()
        assert proc.wait(timeout=30) == 130, rest[-3000:]  # what it said after the signal, if it failed
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stderr.close()
    for pid in pids.values():
        stat = Path(f"/proc/{pid}/stat")
        assert not stat.exists() or stat.read_text().rsplit(")", 1)[1].split()[0] == "Z"


@pytest.mark.parametrize("command", [["service", "sensing", "--robot", "r1"], ["router"]], ids=["service", "router"])
def test_unknown_zenoh_profile_is_a_usage_error_listing_the_known_ones(command, capsys):
    err = _error([*command, "--config", "nowhere"], capsys)
    assert "no Zenoh profile named 'nowhere'" in err and "local" in err


def test_service_whose_module_is_missing_exits_2_with_a_clear_message(router_endpoint, subprocess_env):
    result = subprocess.run([sys.executable, "-m", "teseo", "service", "body=no_such_bridge:build", "--robot", "r1",
                             "--connect", router_endpoint], env=subprocess_env, cwd=ROOT, capture_output=True,
                            text=True, timeout=30, check=False)
    assert result.returncode == 2
    assert "module no_such_bridge is not available" in result.stderr
    assert "[body]" in result.stderr  # logs carry the service name


BAD_WORLD = '{"name": "bad", "walls": [{"a": [0, 0], "b": [1, 0], "thickness": -1}]}'


def test_a_bad_world_file_is_one_line_naming_the_field_not_a_traceback(tmp_path, router_endpoint, subprocess_env):
    bad = tmp_path / "bad.json"
    bad.write_text(BAD_WORLD)
    for argv in (["oracle", "--world", str(bad)],
                 ["service", "simulator", "--robot", "r1", "--world", str(bad), "--connect", router_endpoint]):
        result = subprocess.run([sys.executable, "-m", "teseo", *argv], env=subprocess_env, cwd=ROOT,
                                capture_output=True, text=True, timeout=60, check=False)
        assert result.returncode == 2, (argv, result.stderr)
        assert "walls[0].thickness" in result.stderr and "Traceback" not in result.stderr


def test_a_bad_setting_stops_teseo_run_before_any_service_starts(tmp_path, subprocess_env):
    out = tmp_path / "run"
    result = subprocess.run([sys.executable, "-m", "teseo", "run", "--trials", "1", "--out", str(out),
                             "--extra", "sensing.bogus=1"], env=subprocess_env, cwd=ROOT,
                            capture_output=True, text=True, timeout=60, check=False)
    assert result.returncode == 2, result.stderr
    assert "unknown sensing setting 'sensing.bogus'; known: goal_scale_m" in result.stderr
    assert "Traceback" not in result.stderr and "launcher" not in result.stderr and not out.exists()


@pytest.mark.parametrize("extra, message", [
    ("foo.bar=1", "unknown setting 'foo.bar': a setting is <service>.<field>; services: sim., sensing."),
    ("simulator.ir_noise=0", "unknown setting 'simulator.ir_noise'"),
    ("learner.epsilon=-3", "learner setting 'learner.epsilon' needs a value like 0.1 (a number in [0, 1]), not -3"),
    ("learner.n_directions=0", "'learner.n_directions' needs a value like 16 (one of 16), not 0"),
    ("sim.ir_nosie=0", "unknown simulator setting 'sim.ir_nosie'; did you mean 'sim.ir_noise'?"),
])
def test_every_bad_setting_exits_2_in_one_line_before_any_folder_is_made(extra, message, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--trials", "1", "--out", str(out), "--extra", extra]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1, err
    assert not out.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("argv, level", [(["run"], "INFO"), (["--log-level", "ERROR", "run"], "ERROR"),
                                         (["run", "--log-level", "DEBUG"], "DEBUG"),
                                         (["--log-level", "ERROR", "plot", "x", "--log-level", "WARNING"], "WARNING")])
def test_log_level_is_accepted_before_and_after_the_subcommand(argv, level):
    assert build_parser().parse_args(argv).log_level == level


def test_version_is_the_installed_distributions(capsys):
    from importlib.metadata import version

    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0 and capsys.readouterr().out.strip() == f"teseo {version('teseo')}"


def test_eval_prints_a_table_by_default_and_json_with_the_flag(monkeypatch, capsys):
    import teseo.experiment.greedy_eval

    report = {"checkpoint": "x", "n_episodes": 2, "success_rate": 0.5, "spl": 0.41234, "mean_path_ratio": None,
              "episodes": [{"reason": "goal"}, {"reason": "step_limit"}]}
    monkeypatch.setattr(teseo.experiment.greedy_eval, "evaluate", lambda *a, **k: report)
    assert main(["eval", "--checkpoint", "x", "--no-plots"]) == 0
    assert capsys.readouterr().out.splitlines() == ["checkpoint       x", "n_episodes       2",
                                                    "success_rate     0.500", "spl              0.412",
                                                    "mean_path_ratio  -"]
    assert main(["eval", "--checkpoint", "x", "--no-plots", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {k: v for k, v in report.items() if k != "episodes"}


def test_a_reader_that_goes_away_ends_the_command_without_a_traceback(subprocess_env):
    """`teseo worlds | head -1`: the closed pipe is an exit code (141, as a shell gives), not a traceback."""
    proc = subprocess.Popen([sys.executable, "-m", "teseo", "worlds"], env=subprocess_env, cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()  # before the command writes anything
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 141
    assert "Traceback" not in err and "BrokenPipeError" not in err
