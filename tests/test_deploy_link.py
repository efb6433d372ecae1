"""The learner's link is unreliable (50 ms +- 20 ms, a 2 s outage every 15 s): the run still completes.

The deployment of docs/deploy.md on loopback: the robot's router (mutual TLS, access control) and the
onboard services as processes, the learner as a process that reaches the router's TLS port through the
link emulator (runtime/linkem.py, "hold" outages: the TCP connection survives, the bytes wait, as on
wifi). The trials run from this process, attached to the router like an onboard service.

During an outage the learner's 1 s lease (deploy/offboard.json5) expires at the router, safety reports
``learner_lost`` and forwards nothing: the robot waits where it is. When the link is back the learner
reconnects by itself (connect/retry), its token returns, the runner repeats the trial's start, the
others resend what it missed (docs/faults.md) and the run goes on.
"""

from __future__ import annotations

import threading
import time

import pytest
import zenoh

from runtime.bus import Bus
from runtime.certs import CertsUnavailable, make_certs
from runtime.linkem import LinkEmulator
from runtime.session import free_port, load_config
from schemas import topics as T
from services.options import ServiceOptions
from teseo.experiment.attach import Deployment, run_attached
from teseo.experiment.runner import RunnerConfig
from tests.helpers import wait_until
from tests.test_faults import write_hall

pytestmark = pytest.mark.slow  # ~20 s: selected out with -m "not slow", but part of the full suite (CI)

TRIALS, MAX_STEPS = 2, 80  # in tests/test_faults.py's hall the goal is about 33 steps straight ahead


class Timeline:
    """When (monotonic, in this process) the router routed each motor command, ground truth and safety state."""

    def __init__(self, session: zenoh.Session, robot: str):
        self.lock = threading.Lock()
        self.events: list[tuple[float, str, bytes]] = []
        self._subs = [session.declare_subscriber(f"teseo/{robot}/{topic.name}", self._record)
                      for topic in (T.CMD, T.TRUTH, T.SAFETY_STATE, T.STEP)]

    def _record(self, sample: zenoh.Sample) -> None:
        with self.lock:
            self.events.append((time.monotonic(), str(sample.key_expr).split("/", 2)[2], sample.payload.to_bytes()))

    def times(self, topic) -> list[float]:
        with self.lock:
            return [t for t, key, _ in self.events if key == topic.name]

    def states(self) -> list[tuple[float, str]]:
        from runtime.codec import decode

        with self.lock:
            found = [(t, decode(T.SAFETY_STATE.model, payload)) for t, key, payload in self.events
                     if key == T.SAFETY_STATE.name]
        return [(t, msg.state) for t, msg in found]


def test_a_run_over_an_unreliable_link_completes_waits_safely_in_outages_and_resumes_by_itself(tmp_path):
    try:
        certs = make_certs(tmp_path / "certs")
    except CertsUnavailable as exc:
        pytest.skip(str(exc))
    options = ServiceOptions(robot="r1", world=write_hall(tmp_path), seed=2)
    tls_port, tcp_port = free_port(), free_port()
    link = LinkEmulator("127.0.0.1:0", ("127.0.0.1", tls_port), latency_s=0.05, jitter_s=0.02,
                        outage_every_s=15.0, outage_s=2.0, lifetime_s=300.0, seed=1)
    with link, Deployment(options, certs, tls_port, tcp_port, learner_connect=f"tls/{link.endpoint}") as deployment, \
            zenoh.open(load_config("onboard", connect=[deployment.tcp_endpoint])) as session:
        timeline = Timeline(session, options.robot)
        bus = Bus(session, options.robot, "runner")
        result: dict = {}

        def run() -> None:
            try:
                result["records"] = run_attached(bus, options, trials=TRIALS, max_steps=MAX_STEPS,
                                                 runner_config=RunnerConfig(stall_timeout_s=20.0))
            except Exception as exc:  # noqa: BLE001 -- reported by the assertions below
                result["error"] = exc

        runner = threading.Thread(target=run, daemon=True)
        runner.start()
        # Once the first trial is under way, the schedule starts over: its first outage 1 s later.
        assert wait_until(lambda: len(timeline.times(T.STEP)) >= 3 or not runner.is_alive(), timeout=120.0)
        link.restart_schedule(first_outage_s=1.0)
        runner.join(180.0)
        bus.close()
        exits = deployment.exits()
    assert not runner.is_alive() and "error" not in result, result.get("error")
    assert not exits, exits
    records = result["records"]

    # The run completed and learned.
    assert [r["trial"] for r in records] == [1, 2]
    assert [r["reason"] for r in records] == ["goal", "goal"], records
    assert 0 < records[0]["modules"] <= records[1]["modules"], records  # the network kept what it learned

    # At least one whole outage fell inside the run...
    steps = timeline.times(T.STEP)
    outages = [(down, up) for down, up in link.stats.outages if up is not None and steps[0] < down and up < steps[-1]]
    assert outages, (link.stats.outages, steps[0], steps[-1])
    states = timeline.states()
    for down, up in outages:
        # ...during which the robot stood still: no motor command, no motion (the one in progress when the
        # link went down ends at once, onboard; 0.5 s leaves it time to), and safety said the learner was lost.
        quiet_from = down + 0.5
        assert not [t for t in timeline.times(T.CMD) if quiet_from < t < up]
        assert not [t for t in timeline.times(T.TRUTH) if quiet_from < t < up]
        after = [state for t, state in states if t > down]
        assert "learner_lost" in after, states
        # ...and after which it went on by itself: safety ok again, then motor commands again.
        back = next(t for t, state in states if t > down and state == "ok")
        assert [t for t in timeline.times(T.CMD) if t > back]
    assert sum(r["safety_states"].get("learner_lost", 0) for r in records) >= len(outages)
