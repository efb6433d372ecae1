"""Two real hosts: the robot and the base station in two network namespaces joined by a veth pair.

The robot's namespace runs the router (deploy/onboard-router.json5) and the onboard services, the base
station's the learner (deploy/offboard.json5), which reaches the robot over mutual TLS across the veth
link; the experiment's trials run from a session on the robot (python -m teseo.experiment.attach). Needs root and
the ``ip`` tool (iproute2); without them the test skips and says why. The namespaces get names unique to
the run and are always deleted, with every process left in them (all started by this test).
"""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from runtime.certs import CertsUnavailable, make_certs
from services.options import ServiceOptions
from teseo.experiment.attach import Deployment

ROOT = Path(__file__).resolve().parent.parent
TLS_PORT, TCP_PORT = 7448, 7447  # a fresh namespace has every port free


class NetnsUnavailable(RuntimeError):
    pass


def _ip(*args: str) -> None:
    done = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=20, check=False)
    if done.returncode != 0:
        raise NetnsUnavailable(f"`ip {' '.join(args)}` failed: {done.stderr.strip() or done.returncode}")


class HostPair:
    """Namespaces ``robot`` and ``base`` joined by a veth pair, 169.254.N.1 (robot) <-> 169.254.N.2 (base).

    Link-local addresses inside namespaces made for this test only: the traffic never leaves them.
    """

    def __init__(self):
        tag = f"{os.getpid() % 100000:05d}{random.randrange(1000):03d}"
        self.robot, self.base = f"teseo-{tag}-robot", f"teseo-{tag}-base"
        self.veth = (f"tr{tag}", f"tb{tag}")  # interface names: at most 15 characters
        subnet = random.randrange(1, 255)
        self.robot_ip, self.base_ip = f"169.254.{subnet}.1", f"169.254.{subnet}.2"

    def __enter__(self):
        if shutil.which("ip") is None:
            raise NetnsUnavailable("the `ip` tool (iproute2) is not installed")
        if os.geteuid() != 0:
            raise NetnsUnavailable("network namespaces need root")
        try:
            _ip("netns", "add", self.robot)
            _ip("netns", "add", self.base)
            _ip("link", "add", self.veth[0], "type", "veth", "peer", "name", self.veth[1])
            for ns, dev, address in ((self.robot, self.veth[0], self.robot_ip), (self.base, self.veth[1], self.base_ip)):
                _ip("link", "set", dev, "netns", ns)
                _ip("-n", ns, "addr", "add", f"{address}/30", "dev", dev)
                _ip("-n", ns, "link", "set", "lo", "up")
                _ip("-n", ns, "link", "set", dev, "up")
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc) -> None:
        for ns in (self.robot, self.base):
            pids = subprocess.run(["ip", "netns", "pids", ns], capture_output=True, text=True, check=False).stdout
            for pid in (int(p) for p in pids.split()):
                try:  # only processes of this test's own namespaces (its services, if any outlived stop())
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, check=False)  # takes the veth along
        subprocess.run(["ip", "link", "del", self.veth[0]], capture_output=True, check=False)  # if never moved

    def run(self, ns: str, argv: list[str], timeout: float, env: dict | None = None) -> subprocess.CompletedProcess:
        return subprocess.run(["ip", "netns", "exec", ns, *argv], capture_output=True, text=True, timeout=timeout,
                              env=env, check=False)


@pytest.fixture
def hosts():
    try:
        with HostPair() as pair:
            yield pair
    except NetnsUnavailable as exc:
        pytest.skip(f"no network namespaces here: {exc}")


def _netns_inode(pid: int) -> int:
    return os.stat(f"/proc/{pid}/ns/net").st_ino


def test_learner_on_another_host_over_tls_a_short_run_completes(hosts, tmp_path):
    try:
        certs = make_certs(tmp_path / "certs", sans=[f"IP:{hosts.robot_ip}"])
    except CertsUnavailable as exc:
        pytest.skip(str(exc))
    options = ServiceOptions(robot="r1", world="office_corridor", seed=1)
    deployment = Deployment(options, certs, TLS_PORT, TCP_PORT, tls_host="0.0.0.0", robot_address=hosts.robot_ip,
                            robot_ns=hosts.robot, base_ns=hosts.base)
    env = deployment._env()
    with deployment:
        driver = hosts.run(hosts.robot, [sys.executable, "-m", "teseo.experiment.attach", "--connect", deployment.tcp_endpoint,
                                         "--trials", "2", "--max-steps", "12", "--alive-timeout", "60"],
                           timeout=240, env=env)
        pids = deployment.launcher.pids()
        # Each side really is on its own host: the learner's network namespace is not the router's,
        # and from the base station the robot's plain-TCP port (loopback only) cannot be reached.
        assert _netns_inode(pids["learner"]) != _netns_inode(pids["router"])
        connect = ("import socket, sys; s = socket.socket(); s.settimeout(3); "
                   f"sys.exit(s.connect_ex(('{hosts.robot_ip}', {TCP_PORT})))")
        probe = hosts.run(hosts.base, [sys.executable, "-c", connect], timeout=30)
        assert probe.returncode != 0
        assert not deployment.exits(), deployment.exits()
    assert driver.returncode == 0, driver.stderr[-4000:]
    records = [json.loads(line) for line in driver.stdout.splitlines() if line.startswith("{")]
    assert [r["trial"] for r in records] == [1, 2]
    assert all(r["reason"] in ("goal", "step_limit") and r["steps"] > 0 for r in records), records
    assert records[-1]["exemplars"] > 0  # the learner, on the other host, learned
