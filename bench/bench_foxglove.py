"""What the live Foxglove view costs a run: steps/s without it, with ``--foxglove``, and with a client watching.

Runs the same in-process experiment (same seed, so the same trials) in one process, alternating the
``--modes`` ``--repeats`` times: ``none``, no recorder at all; ``record``, ``--record`` (the file, its
Foxglove channels included); ``record-raw``, the file without its Foxglove channels (as before them); ``live``, ``--foxglove 0`` (the recorder converts every message and the
SDK's server streams it, nobody connected, no file); ``watched``, the same with a WebSocket client
subscribed to every channel (what the Foxglove app does; in another process, as the app is). Prints the median steps/s of
each (steps / the trials' wall time, start-up excluded), the median CPU time of this process per step
(the server's threads included; start-up included), and their ratios to the first. On a shared machine
the CPU time per step is the steadier figure: other work takes wall time, not this process's CPU.

    nice -n 10 .venv/bin/python bench/bench_foxglove.py [--trials 2] [--max-steps 60] [--repeats 3]
"""

from __future__ import annotations

import argparse
import asyncio
import io
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

from services.options import ServiceOptions
from teseo.experiment import plan as experiment
from teseo.experiment.plan import ExperimentConfig, run

warnings.simplefilter("ignore", DeprecationWarning)  # the SDK's own foxglove.schemas alias


async def watch(url: str) -> int:
    """Subscribe to every channel the server at ``url`` advertises; the messages received until it stops."""
    from websockets.asyncio.client import connect
    from websockets.exceptions import ConnectionClosed

    received = next_id = 0
    async with connect(url, subprotocols=["foxglove.sdk.v1"], open_timeout=10, max_size=None) as ws:
        print("connected", flush=True)
        try:
            async for message in ws:
                if isinstance(message, bytes):
                    received += 1
                    continue
                body = json.loads(message)
                if body.get("op") == "advertise":
                    subs = [{"id": next_id + i, "channelId": c["id"]} for i, c in enumerate(body["channels"])]
                    next_id += len(subs)
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        except ConnectionClosed:
            pass
    return received


class Watcher:
    """:func:`watch` in another process, as the Foxglove app is: its decoding takes no time from the run's."""

    def __init__(self, url: str):
        self.proc = subprocess.Popen([sys.executable, __file__, "--watch", url], stdout=subprocess.PIPE, text=True)
        assert self.proc.stdout.readline().strip() == "connected"  # before the first trial starts

    def close(self) -> int:
        out, _ = self.proc.communicate(timeout=30)  # it ends when the server stops
        return int(out.strip().splitlines()[-1])


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def once(mode: str, args: argparse.Namespace, tmp: Path, n: int) -> tuple[float, float, int]:
    """steps/s and CPU ms per step of one run in ``mode`` (none, live, watched), the messages a watcher got."""
    config = ExperimentConfig(options=ServiceOptions(seed=args.seed), trials=args.trials, max_steps=args.max_steps,
                              out=str(tmp / f"{mode}-{n}"), inproc=True, plots=False,
                              record=mode.startswith("record"), foxglove_port=0 if mode in ("live", "watched") else None)
    watcher: list[Watcher] = []
    make = experiment._recorder

    def recorder(*a, **k):
        rec = make(*a, **k)
        if mode == "watched":  # connect as soon as the server is up, before the trials start
            watcher.append(Watcher(rec.live.url))
        if mode == "record-raw":
            rec.foxglove = False
        return rec

    experiment._recorder = recorder
    cpu = _cpu_s()
    try:
        result = run(config, out=io.StringIO(), err=io.StringIO(), quiet=True)
        cpu = _cpu_s() - cpu
    finally:
        experiment._recorder = make
    received = sum(w.close() for w in watcher)
    trial_s = sum(t["wall_s"] for t in result.trials)
    return result.steps / trial_s, 1e3 * cpu / result.steps, received


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=2)
    parser.add_argument("--max-steps", type=int, default=60)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--modes", default="none,live,watched", help="of none, record-raw, record, live, watched")
    parser.add_argument("--watch", default=None, metavar="URL", help=argparse.SUPPRESS)  # the watcher process
    args = parser.parse_args()
    if args.watch:
        print(asyncio.run(watch(args.watch)))
        return
    modes = tuple(args.modes.split(","))
    speeds: dict[str, list[float]] = {m: [] for m in modes}
    cpus: dict[str, list[float]] = {m: [] for m in modes}
    received = 0
    with tempfile.TemporaryDirectory() as tmp:
        for n in range(args.repeats):
            for mode in modes:
                rate, cpu, got = once(mode, args, Path(tmp), n)
                speeds[mode].append(rate)
                cpus[mode].append(cpu)
                received = max(received, got)
    base, base_cpu = statistics.median(speeds[modes[0]]), statistics.median(cpus[modes[0]])
    for mode in modes:
        med, cpu = statistics.median(speeds[mode]), statistics.median(cpus[mode])
        print(f"{mode:>8}: {med:7.1f} steps/s (runs: {', '.join(f'{s:.1f}' for s in speeds[mode])}), ratio to {modes[0]} "
              f"{med / base:.2f}; {cpu:5.2f} CPU ms/step (runs: {', '.join(f'{c:.2f}' for c in cpus[mode])}), "
              f"ratio {cpu / base_cpu:.2f}")
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    print(f"the watcher received {received} messages in its last run")


if __name__ == "__main__":
    main()
