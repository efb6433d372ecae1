"""Steps per second and the safety routine's latency, with the learner's link direct or emulated.

The deployment of docs/deploy.md on loopback, every service its own OS process (teseo.experiment.attach.Deployment):
the robot's router (mutual TLS, access control) with the simulator, sensing, safety and evaluator, and
the learner, which reaches the router's TLS port either directly or through the link emulator
(runtime/linkem.py: 50 ms +- 20 ms one way, optionally a 2 s outage every 15 s). The trials run from
this process (teseo.experiment.attach.run_attached), which also watches the router's traffic:

* steps/s: executed steps / wall time of the trials (barrier and reset included);
* safety latency in the run: for every sub-step, from the body's sub-step Scan to safety's
  SafetyVerdict, both as this process's onboard session receives them (raw Zenoh callbacks):
  scan -> router -> safety -> router;
* emergency stop latency: after the trials, with the learner still connected (through the emulator
  when there is one), this process publishes sub-step scans with an obstacle 5 cm ahead, one at a
  time, as bench/bench_safety_latency.py does, and times each from just before the put to the
  ``stop_retract`` verdict's raw callback.

None of the safety traffic crosses the learner's link, so it should not change with the link.

    .venv/bin/python bench/bench_link.py [--trials 3] [--max-steps 60] [--stops 300] [--cases direct,link,outages]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import zenoh

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from runtime.bus import Bus
from runtime.certs import make_certs
from runtime.codec import decode
from runtime.linkem import LinkEmulator
from runtime.session import free_port, load_config
from schemas import N_BUMPERS, Header, Pose2D, Scan
from schemas import topics as T
from services.options import ServiceOptions
from teseo.experiment.attach import EVERY_SERVICE, Deployment, run_attached, wait_alive
from teseo.experiment.runner import RunnerConfig

STOP_TRIAL = 10_000  # the trial number of the obstacle scans published after the run
CASES = {
    "direct": None,
    "link": {"latency_s": 0.05, "jitter_s": 0.02, "outage_every_s": None},
    "outages": {"latency_s": 0.05, "jitter_s": 0.02, "outage_every_s": 15.0, "outage_s": 2.0},
}


class VerdictClock:
    """Receive time of every sub-step scan and verdict, keyed by (trial, step, substep)."""

    def __init__(self, session: zenoh.Session, robot: str):
        self.scans: dict[tuple, int] = {}
        self.verdicts: dict[tuple, tuple[int, str]] = {}
        self.lock = threading.Lock()
        self._subs = [
            session.declare_subscriber(f"teseo/{robot}/{T.SCAN.name}",
                                       zenoh.handlers.Callback(self._scan, indirect=False)),
            session.declare_subscriber(f"teseo/{robot}/{T.VERDICT.name}",
                                       zenoh.handlers.Callback(self._verdict, indirect=False)),
        ]

    def _scan(self, sample: zenoh.Sample) -> None:
        now = time.perf_counter_ns()
        scan = decode(T.SCAN.model, sample.payload.to_bytes())
        if scan.phase == "substep":
            with self.lock:
                self.scans.setdefault((scan.header.trial, scan.header.step, scan.substep), now)

    def _verdict(self, sample: zenoh.Sample) -> None:
        now = time.perf_counter_ns()
        v = decode(T.VERDICT.model, sample.payload.to_bytes())
        with self.lock:
            self.verdicts.setdefault((v.header.trial, v.header.step, v.substep), (now, v.verdict))

    def latencies_ms(self, kind: str | None = None) -> np.ndarray:
        with self.lock:
            return np.array([(t - self.scans[key]) / 1e6 for key, (t, verdict) in self.verdicts.items()
                             if key in self.scans and key[0] != STOP_TRIAL and (kind is None or verdict == kind)])


def obstacle_scan(substep: int) -> Scan:
    """Travelling at 0 deg with the turret at 0: infrared 0 (straight ahead) reads 5 cm."""
    return Scan(header=Header(robot="r1", trial=STOP_TRIAL, step=0), phase="substep", substep=substep,
                sonar_m=[3.0] * 16, ir_m=[0.05] + [0.6] * 15, bumpers=[False] * N_BUMPERS,
                odom=Pose2D(x=0.0, y=0.0, theta_deg=0.0), turret_deg=0.0)


def stop_latencies_ms(session: zenoh.Session, robot: str, count: int) -> np.ndarray:
    """Publish ``count`` obstacle scans one by one; put -> stop verdict (raw callback) for each."""
    got: dict[int, int] = {}
    arrived = threading.Condition()

    def on_verdict(sample: zenoh.Sample) -> None:
        now = time.perf_counter_ns()
        v = decode(T.VERDICT.model, sample.payload.to_bytes())
        if v.header.trial == STOP_TRIAL and v.verdict == "stop_retract":
            with arrived:
                got.setdefault(v.substep, now)
                arrived.notify()

    sub = session.declare_subscriber(f"teseo/{robot}/{T.VERDICT.name}",
                                     zenoh.handlers.Callback(on_verdict, indirect=False))
    body = Bus(session, robot, "bench-body")
    time.sleep(0.3)  # the subscription reaches the router
    sent = {}
    for k in range(1, count + 1):
        sent[k] = time.perf_counter_ns()
        body.put(T.SCAN, obstacle_scan(k))
        with arrived:
            if not arrived.wait_for(lambda k=k: k in got, timeout=2.0):
                raise SystemExit(f"no stop verdict for sub-step {k}")
    sub.undeclare()
    body.close()
    return np.array([(got[k] - sent[k]) / 1e6 for k in sent][min(20, count // 10):])  # first ones: warm-up


def run_case(name: str, certs: Path, trials: int, max_steps: int, seed: int, stops: int) -> dict:
    options = ServiceOptions(robot="r1", world="office_corridor", seed=seed)
    tls_port, tcp_port = free_port(), free_port()
    link = None
    if CASES[name] is not None:
        link = LinkEmulator("127.0.0.1:0", ("127.0.0.1", tls_port), lifetime_s=1800.0, **CASES[name]).start()
    connect = f"tls/{link.endpoint}" if link else None
    try:
        with Deployment(options, certs, tls_port, tcp_port, learner_connect=connect) as deployment, \
                zenoh.open(load_config("onboard", connect=[deployment.tcp_endpoint])) as session:
            clock = VerdictClock(session, options.robot)
            bus = Bus(session, options.robot, "runner")
            wait_alive(bus, EVERY_SERVICE, 60.0)
            if link is not None and link.profile.outage_every_s:
                link.restart_schedule(first_outage_s=5.0)  # outages from 5 s into the trials, every 15 s
            t0 = time.monotonic()
            records = run_attached(bus, options, trials=trials, max_steps=max_steps,
                                   runner_config=RunnerConfig(stall_timeout_s=30.0))
            trials_wall = time.monotonic() - t0
            emergency = stop_latencies_ms(session, options.robot, stops) if stops else np.array([])
            bus.close()
    finally:
        if link is not None:
            link.stop()
    trials_s = sum(r["wall_s"] for r in records)
    steps = sum(r["steps"] for r in records)
    return {"case": name, "steps": steps, "trials_s": trials_s, "wall_s": trials_wall, "emergency_ms": emergency,
            "aborted": sum(r["reason"] == "aborted" for r in records),
            "ends": [f"{r['reason']}@{r['steps']}" for r in records],
            "learner_lost": sum(r["safety_states"].get("learner_lost", 0) for r in records),
            "outages": len(link.stats.outages) if link else 0,
            "verdict_ms": clock.latencies_ms(), "run_stop_ms": clock.latencies_ms("stop_retract")}


def _pct(d: np.ndarray) -> str:
    if len(d) == 0:
        return "n/a"
    p50, p90, p99 = np.percentile(d, [50, 90, 99])
    return f"p50 {p50:.2f}  p90 {p90:.2f}  p99 {p99:.2f}  max {d.max():.2f} ms (n={len(d)})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--max-steps", type=int, default=60)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--stops", type=int, default=300, help="obstacle scans timed after the trials (0: none)")
    ap.add_argument("--cases", default="direct,link,outages", help=f"some of {', '.join(CASES)}")
    args = ap.parse_args()
    cases = [c for c in args.cases.split(",") if c]
    with tempfile.TemporaryDirectory() as tmp:
        certs = make_certs(Path(tmp) / "certs")
        results = [run_case(name, certs, args.trials, args.max_steps, args.seed, args.stops) for name in cases]
    print(f"learner link: {args.trials} trials x <= {args.max_steps} steps per case, office_corridor, seed "
          f"{args.seed}, lockstep, every service its own process, {os.cpu_count()} CPUs")
    base = results[0]["steps"] / results[0]["trials_s"] if results else None
    for r in results:
        rate = r["steps"] / r["trials_s"]
        print(f"  {r['case']:8s} {r['steps']:4d} steps in {r['trials_s']:6.1f} s: {rate:6.1f} steps/s "
              f"({rate / base:.2f}x {results[0]['case']}); outages {r['outages']}, learner_lost reported "
              f"{r['learner_lost']}; trials {', '.join(r['ends'])}")
    print("  safety latency in the run, sub-step scan -> verdict (as routed by the robot's router):")
    for r in results:
        print(f"    {r['case']:8s} every verdict: {_pct(r['verdict_ms'])}")
        if len(r["run_stop_ms"]):
            print(f"    {'':8s} stops only:    {_pct(r['run_stop_ms'])}")
    print("  emergency stop latency, obstacle scan put -> stop_retract verdict, learner connected:")
    for r in results:
        print(f"    {r['case']:8s} {_pct(r['emergency_ms'])}")


if __name__ == "__main__":
    main()
