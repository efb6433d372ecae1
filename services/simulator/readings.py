"""The body's readings and motions as the messages the simulator publishes.

One place for the conversion, used by the simulator's Zenoh node and by the in-process
robot (``services.local_robot``), so that both runs publish the very same values.
"""

from __future__ import annotations

from collections.abc import Sequence

from schemas import BeaconReading, GroundTruth, Header, Pose2D, Scan, StepReport
from services.robot import wrap_deg
from services.simulator.beacon import Sighting
from services.simulator.core import Pose, Reading, StepOutcome


def pose_message(pose: Pose) -> Pose2D:
    return Pose2D(x=float(pose[0]), y=float(pose[1]), theta_deg=float(wrap_deg(pose[2])))


def truth_message(pose: Pose, header: Header, path_m: float = 0.0, collision: bool = False,
                  hit: Sequence[str] = ()) -> GroundTruth:
    """Where the body really is, and what it hit (the runner's and the benchmarks' view, never the robot's)."""
    return GroundTruth(header=header, pose=pose_message(pose), path_m=path_m, collision=collision, hit=list(hit))


def beacon_message(seen: Sighting, header: Header) -> BeaconReading:
    return BeaconReading(header=header, detected=seen.detected, bearing_deg=seen.bearing_deg,
                         range_m=None if seen.range_m is None else float(seen.range_m))


def scan_message(reading: Reading, header: Header, phase: str) -> Scan:
    return Scan(header=header, phase=phase, substep=reading.substep,
                sonar_m=reading.sonar_m.tolist(), ir_m=reading.ir_m.tolist(), bumpers=reading.bumpers.tolist(),
                odom=pose_message(reading.odom), turret_deg=float(wrap_deg(reading.turret_deg)))


def report_message(outcome: StepOutcome, header: Header) -> StepReport:
    return StepReport(header=header, travelled_m=outcome.travelled_m, commanded_m=outcome.commanded_m,
                      clearance_m=outcome.clearance_m, collision=outcome.collision, stopped=outcome.stopped,
                      retracted_m=outcome.retracted_m, substeps=outcome.substeps, odom=pose_message(outcome.odom),
                      contact_deg=outcome.contact_deg)
