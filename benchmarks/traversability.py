"""The robot's slope limits, measured in MuJoCo: on planes of 10 to 30 degrees, can the
robot of models/ climb, turn in place and hold still?

Each slope is a heightfield plane (1 m per plan unit, 5 cm cells, the testbed's contacts and
1.25 ms step) with one robot, settled for 1 s with its wheels held, then:

* climb: both wheels at the speed for 0.3 m/s along the surface, facing uphill, for 10 s;
  the figure is the uphill progress over the commanded distance;
* turn: wheels opposed at 0.1 m/s each (about 0.7 rad/s in place), for 10 s; the figure is
  how far the robot slid downhill;
* hold: wheels held (velocity servos at 0), for 10 s; the downhill creep.

A robot whose chassis up-axis leans more than 60 degrees from vertical has tipped.
convnav.flat.ROBOT_MAX_SLOPE_DEG (20) is the steepest slope tried with climb >= 0.75, a
turn that slides less than 0.2 m and no tipping. Held wheels creep at every slope (the
wheels are velocity servos: creep speed is the gravity torque over kv); while driving the
controller's catch-up term makes the creep good. Prints one row per slope and the limit.

    .venv/bin/python benchmarks/traversability.py
"""

from __future__ import annotations

import math
import time

import mujoco
import numpy as np

from convnav.flat import ROBOT_MAX_SLOPE_DEG
from convnav.grid_hill import GridHill
from validation.scene import WHEEL_RADIUS_M, build_scene
from validation.terrain import TerrainScale, build_terrain

SLOPES_DEG = (10.0, 15.0, 20.0, 25.0, 30.0)
TIMESTEP_S = 0.00125
SIZE_M = 12.0
SPEED_MPS = 0.3
TURN_MPS = 0.1


def _plane(slope_deg: float) -> GridHill:
    ys = np.linspace(0.0, SIZE_M, 25)
    heights = np.tile((math.tan(math.radians(slope_deg)) * ys)[:, None], (1, 25))
    return GridHill(heights, (0.0, SIZE_M), (0.0, SIZE_M), degree=3)


def _run(slope_deg: float, left_mps: float, right_mps: float) -> tuple[float, float, bool]:
    """(uphill progress [m], downhill slide [m], tipped) after settling and 10 s of driving."""
    hill = _plane(slope_deg)
    terrain = build_terrain(hill, TerrainScale(horizontal_m=1.0, vertical_m=1.0, cell_m=0.05,
                                               margin=0.0))
    start = np.array([[SIZE_M / 2, SIZE_M / 2]])
    model = build_scene(terrain, start, [math.pi / 2], timestep=TIMESTEP_S)  # facing uphill
    data = mujoco.MjData(model)
    body = model.body("nominal").id
    steps = lambda s: round(s / TIMESTEP_S)  # noqa: E731
    data.ctrl[:] = 0.0
    for _ in range(steps(1.0)):
        mujoco.mj_step(model, data)
    y0 = float(data.xpos[body, 1])
    data.ctrl[:] = [left_mps / WHEEL_RADIUS_M, right_mps / WHEEL_RADIUS_M]
    lowest = y0
    tipped = False
    for _ in range(steps(10.0)):
        mujoco.mj_step(model, data)
        lowest = min(lowest, float(data.xpos[body, 1]))
        tipped |= bool(data.xmat[body].reshape(3, 3)[2, 2] < math.cos(math.radians(60.0)))
    return float(data.xpos[body, 1]) - y0, y0 - lowest, tipped


def main() -> None:
    t0 = time.perf_counter()
    print(f"slope limits of models/ (1.25 ms step, 10 s each; limit in convnav.flat: "
          f"{ROBOT_MAX_SLOPE_DEG:g} deg)")
    print(f"{'slope':>6} {'climb':>7} {'turn slide m':>12} {'hold creep m':>12}  tipped")
    limit: float | None = None
    failed = False  # the limit is the last of an unbroken run from the gentlest slope
    for s in SLOPES_DEG:
        up, _, tip_c = _run(s, SPEED_MPS, SPEED_MPS)
        climb = up / (SPEED_MPS * 10.0 * math.cos(math.radians(s)))
        _, slide, tip_t = _run(s, -TURN_MPS, TURN_MPS)
        _, creep, tip_h = _run(s, 0.0, 0.0)
        tips = ",".join(n for n, t in (("climb", tip_c), ("turn", tip_t), ("hold", tip_h)) if t)
        print(f"{s:>5g}° {climb:>7.2f} {slide:>12.3f} {creep:>12.3f}  {tips or 'no'}")
        driven = climb >= 0.75 and slide < 0.2 and not tips
        if driven and (limit is not None or s == SLOPES_DEG[0]) and not failed:
            limit = s
        failed |= not driven
    print(f"steepest slope driven (climb >= 0.75, turn slide < 0.2 m, no tip): {limit} deg; "
          f"convnav.flat.ROBOT_MAX_SLOPE_DEG = {ROBOT_MAX_SLOPE_DEG:g} "
          f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
