"""What the goal beacon costs a step: the beacon sensor's reading against a whole in-process control step
(LocalRobot: gate, eight sub-step scans and verdicts, report, settled scan, sensing, evaluator), and the
control steps per second with the beacon on against off, alternated over rounds in one run (the median).

    .venv/bin/python bench/bench_beacon.py [--steps 200] [--rounds 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

from services.local_robot import LocalRobot
from services.simulator.config import SimConfig
from services.simulator.core import Body
from services.simulator.world import load_world


def per_call(fn, n: int) -> float:
    start = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - start) / n


def steps_per_s(beacon_m: float, steps: int) -> float:
    robot = LocalRobot("office_corridor", seed=0, sim=SimConfig(beacon_range_m=beacon_m))
    try:
        robot.start_trial(1, max_steps=steps)
        start = time.perf_counter()
        for k in range(steps):
            robot.step(45.0 if k % 2 else -45.0)  # to and fro in the office: always a free step
        return steps / (time.perf_counter() - start)
    finally:
        robot.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    body = Body(load_world("office_corridor"), SimConfig(beacon_range_m=20.0))
    try:
        beacon = per_call(body.beacon, 2000)
    finally:
        body.close()
    steps_per_s(0.0, 20)  # warm up (pybullet, numpy)
    ratios, rates = [], []
    for _ in range(args.rounds):
        off, on = steps_per_s(0.0, args.steps), steps_per_s(5.0, args.steps)
        ratios.append(on / off)
        rates.append(off)
    step = 1.0 / statistics.median(rates)
    print(f"one beacon reading / one control step: {beacon / step:.3f}")
    print(f"control steps per second, beacon on / off: median {statistics.median(ratios):.3f} over {args.rounds} "
          f"rounds of {args.steps} steps (min {min(ratios):.3f}, max {max(ratios):.3f})")


if __name__ == "__main__":
    main()
