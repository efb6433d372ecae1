"""The process supervisor: children start, crashes are reported, respawns back off, nothing is orphaned.

Liveness is read from /proc (a zombie counts as dead: its parent may be gone and
the container's init may not reap it), and each test's children carry a unique
marker in their argv so a recycled pid can never be mistaken for one of them.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from runtime.launcher import ChildEvent, ChildSpec, Launcher

ROOT = Path(__file__).resolve().parent.parent


def _marker() -> str:
    return f"teseo-test-{uuid.uuid4().hex}"


def _sleeper(marker: str, seconds: int = 120) -> list[str]:
    return [sys.executable, "-c", f"import time; time.sleep({seconds})", marker]


def _alive(pid: int, marker: str) -> bool:
    """True if ``pid`` is a live (not zombie) process whose argv contains ``marker``."""
    try:
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
        stat = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return False
    state = stat.rsplit(")", 1)[1].split()[0]
    return marker.encode() in cmdline and state not in ("Z", "X")


def _wait_until(predicate, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return predicate()


def _kinds(events: list[ChildEvent], name: str) -> list[str]:
    return [e.kind for e in events if e.name == name]


# A launcher in its own process, as `teseo run` is: it prints its children's pids once its
# signal handlers are installed, then runs until SIGINT/SIGTERM.
_LAUNCHER_SCRIPT = """
import json, sys
from runtime.launcher import ChildSpec, Launcher
marker, n = sys.argv[1], int(sys.argv[2])
sleeper = [sys.executable, "-c", "import time; time.sleep(120)", marker]
launcher = Launcher([ChildSpec(f"sleeper{i}", sleeper) for i in range(n)], grace_s=3.0).start()
sig = launcher.run_until_signal(on_ready=lambda: print(json.dumps(launcher.pids()), flush=True))
print("stopped", sig, flush=True)
"""


@pytest.fixture
def launcher_process(subprocess_env):
    """Start a launcher subprocess with 3 sleeping children; yield (process, {name: pid}, marker)."""
    marker = _marker()
    proc = subprocess.Popen([sys.executable, "-c", _LAUNCHER_SCRIPT, marker, "3"], env=subprocess_env,
                            cwd=ROOT, stdout=subprocess.PIPE, text=True)
    pids: dict[str, int] = {}
    try:
        pids = json.loads(proc.stdout.readline())
        yield proc, pids, marker
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
        proc.stdout.close()
        for pid in pids.values():  # never leave a sleeper behind, whatever the test did
            if _alive(pid, marker):
                os.kill(pid, signal.SIGKILL)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_signal_to_launcher_stops_every_child_and_exits_cleanly(launcher_process, sig):
    proc, pids, marker = launcher_process
    assert sorted(pids) == ["sleeper0", "sleeper1", "sleeper2"]
    assert all(_alive(pid, marker) for pid in pids.values())
    proc.send_signal(sig)
    out, _ = proc.communicate(timeout=20)
    assert proc.returncode == 0
    assert out.split() == ["stopped", str(int(sig))]
    assert not any(_alive(pid, marker) for pid in pids.values())


def test_sigkill_of_launcher_leaves_no_orphan(launcher_process):
    proc, pids, marker = launcher_process
    assert all(_alive(pid, marker) for pid in pids.values())
    proc.kill()
    proc.wait()
    # The children get PR_SET_PDEATHSIG's SIGKILL from the kernel as soon as the launcher dies.
    assert _wait_until(lambda: not any(_alive(pid, marker) for pid in pids.values()))


def test_starts_n_children_and_stop_terminates_them():
    marker = _marker()
    with Launcher([ChildSpec(f"c{i}", _sleeper(marker)) for i in range(4)], grace_s=3.0) as launcher:
        pids = launcher.pids()
        assert sorted(pids) == ["c0", "c1", "c2", "c3"]
        assert all(_alive(pid, marker) for pid in pids.values())
    assert not any(_alive(pid, marker) for pid in pids.values())
    stopped = [e for e in launcher.events if e.kind == "stopped"]
    assert sorted(e.name for e in stopped) == ["c0", "c1", "c2", "c3"]
    assert {e.returncode for e in stopped} == {-signal.SIGTERM}


def test_crashing_child_is_reported_with_name_and_exit_code(caplog):
    seen: list[ChildEvent] = []
    with caplog.at_level("WARNING", logger="teseo.launcher"), \
            Launcher([ChildSpec("crasher", [sys.executable, "-c", "import sys; sys.exit(3)"])],
                     on_event=seen.append) as launcher:
        assert launcher.wait_for(lambda ev: "exited" in _kinds(ev, "crasher"))
    exited = next(e for e in launcher.events if e.kind == "exited")
    assert (exited.name, exited.returncode) == ("crasher", 3)
    assert exited in seen  # the callback saw it too
    assert "crasher" in caplog.text and "exited with code 3" in caplog.text
    assert "respawning" not in _kinds(launcher.events, "crasher")  # respawn is off by default


def test_respawn_backs_off_exponentially_and_gives_up_after_max_respawns():
    spec = ChildSpec("flaky", [sys.executable, "-c", "import sys; sys.exit(7)"], respawn=True,
                     max_respawns=3, backoff_s=0.02)
    with Launcher([spec]) as launcher:
        assert launcher.wait_for(lambda ev: "gave_up" in _kinds(ev, "flaky"))
    kinds = _kinds(launcher.events, "flaky")
    assert kinds == ["started", "exited", "respawning"] * 3 + ["started", "exited", "gave_up"]
    delays = [e.delay_s for e in launcher.events if e.kind == "respawning"]
    assert delays == pytest.approx([0.02, 0.04, 0.08])
    starts = [e.time for e in launcher.events if e.kind == "started"]
    exits = [e.time for e in launcher.events if e.kind == "exited"]
    assert all(start >= exit_ + delay for start, exit_, delay in zip(starts[1:], exits, delays, strict=False))
    assert {e.returncode for e in launcher.events if e.kind == "exited"} == {7}


def test_killed_child_with_respawn_comes_back_with_a_new_pid():
    marker = _marker()
    with Launcher([ChildSpec("body", _sleeper(marker), respawn=True, backoff_s=0.01)]) as launcher:
        first = launcher.pid("body")
        launcher.kill("body", signal.SIGKILL)
        assert launcher.wait_for(lambda ev: _kinds(ev, "body").count("started") == 2)
        exited = next(e for e in launcher.events if e.kind == "exited")
        assert exited.returncode == -signal.SIGKILL
        second = launcher.pid("body")
        assert second not in (None, first) and _alive(second, marker)
    assert not _alive(second, marker)


def test_restart_replaces_the_child_without_counting_a_respawn():
    marker = _marker()
    with Launcher([ChildSpec("sensing", _sleeper(marker))], grace_s=3.0) as launcher:
        first = launcher.pid("sensing")
        second = launcher.restart("sensing")
        assert second != first and launcher.pid("sensing") == second
        assert not _alive(first, marker) and _alive(second, marker)
        assert _kinds(launcher.events, "sensing") == ["started", "stopped", "started"]


def test_child_ignoring_sigterm_is_killed_after_the_grace_period_with_its_grandchildren(tmp_path):
    marker = _marker()
    ready, grandchild_file = tmp_path / "ready", tmp_path / "grandchild"
    stubborn = (
        "import signal, subprocess, sys, time, pathlib\n"
        "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
        f"g = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(120)', {marker!r}])\n"
        f"pathlib.Path({str(grandchild_file)!r}).write_text(str(g.pid))\n"
        f"pathlib.Path({str(ready)!r}).touch()\n"
        "time.sleep(120)\n"
    )
    with Launcher([ChildSpec("stubborn", [sys.executable, "-c", stubborn, marker])], grace_s=0.3) as launcher:
        pid = launcher.pid("stubborn")
        assert _wait_until(ready.exists)
        grandchild = int(grandchild_file.read_text())
        assert _alive(grandchild, marker)
    assert not _alive(pid, marker) and not _alive(grandchild, marker)
    stopped = next(e for e in launcher.events if e.kind == "stopped")
    assert stopped.returncode == -signal.SIGKILL


def test_unknown_child_name_is_a_clear_error():
    with Launcher([]) as launcher, pytest.raises(KeyError, match="no child named 'ghost'"):
        launcher.kill("ghost")
