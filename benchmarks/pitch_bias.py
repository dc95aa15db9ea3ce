"""What the robot's tilt reads on a perfect plane, by physics step: the testbed's slope bias.

On a plane the heightfield's facets are exact, so whatever a driving robot's chassis
up-axis says beyond the true slope is the robot-and-contact model's own error at that
physics step. For each step, slope and heading (relative to the uphill direction) one
robot plus two copies drive a straight 30 m line at the DEM speed (0.5 m/s, 1 m per plan
unit); the recorded chassis up-axis after the first quarter of the run is turned into a
gradient (``validation.robot.gradient_from_up``) and compared with the plane's. Printed:
the error along the heading (a pitch bias) and across it (a roll bias), in degrees of
tilt, and the heading error that the pitch bias causes on ground of 1.5 degrees when the
robot drives across the slope, atan(bias / tan 1.5 deg).

    .venv/bin/python benchmarks/pitch_bias.py [--steps 0.005,0.0025,0.00125]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from convnav.grid_hill import GridHill
from convnav.plan import Plan, Segments
from validation.robot import gradient_from_up, up_from_quat
from validation.swarm import SwarmOptions, at_timestep, rollout
from validation.terrain import TerrainScale

SIZE_M = 200.0
RUN_M = 30.0
SPEED_MPS = 0.5


def bias(step: float, slope_deg: float, heading_deg: float) -> tuple[float, float]:
    """(pitch, roll) bias [deg of tilt] of a robot driving at ``heading_deg`` from uphill."""
    s = math.tan(math.radians(slope_deg))
    xs = np.linspace(0.0, SIZE_M, 21)
    hill = GridHill(np.tile(s * xs, (xs.size, 1)), (0.0, SIZE_M), (0.0, SIZE_M))
    t = math.radians(heading_deg)
    ahead = np.array([math.cos(t), math.sin(t)])
    start = 0.5 * SIZE_M - 0.5 * RUN_M * ahead
    plan = Plan(hill={"kind": "paper"}, start=(float(start[0]), float(start[1])),
                goal=(0.5 * SIZE_M, 0.5 * SIZE_M),
                segments=Segments(theta=np.array([t]), p=np.array([1.0]), alpha=np.array([1.0]),
                                  duration=np.array([RUN_M])),
                goal_half_width=5.0)
    o = at_timestep(SwarmOptions(particles=3, target_speed_mps=SPEED_MPS,
                                 scale=TerrainScale(1.0, 1.0, 2.0, margin=0.0)), step)
    r = rollout(plan, hill, o, time_scale=SPEED_MPS)
    g = gradient_from_up(up_from_quat(r.quats[r.quats.shape[0] // 4:, 0]), 1.0, 1.0)
    err = np.degrees(np.arctan(g) - np.arctan([s, 0.0]))  # per axis, small angles
    across = np.array([-math.sin(t), math.cos(t)])
    return float(np.mean(err @ ahead)), float(np.mean(err @ across))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", default="0.005,0.0025,0.00125")
    ap.add_argument("--slopes", default="1.5,3,10,20")
    ap.add_argument("--headings", default="0,90,180")
    args = ap.parse_args()
    gentle = math.tan(math.radians(1.5))
    print("| step [ms] | slope [deg] | heading from uphill [deg] | pitch bias [deg] | "
          "roll bias [deg] | heading error it causes across 1.5 deg ground [deg] |")
    print("|---|---|---|---|---|---|")
    for step in (float(v) for v in args.steps.split(",")):
        for slope in (float(v) for v in args.slopes.split(",")):
            for heading in (float(v) for v in args.headings.split(",")):
                pitch, roll = bias(step, slope, heading)
                cause = math.degrees(math.atan(math.tan(math.radians(pitch)) / gentle))
                print(f"| {1e3 * step:g} | {slope:g} | {heading:g} | {pitch:+.4f} | "
                      f"{roll:+.4f} | {cause:+.2f} |", flush=True)


if __name__ == "__main__":
    main()
