"""Does the physics nominal robot follow a long plan on a DEM, and where does it leave it?

Rolls a plan out (3 robots + nominal, 5 ms) with the robots' own tilt sensing and with the
exact slope (the diagnostic), and prints, at tenths of the run, how far the physics nominal
is from the kinematic nominal path and the slope under it. A robot that follows with the
exact slope and not with its tilt is let down by its slope sensing, not by the plan or by
its locomotion.

    .venv/bin/python benchmarks/dem_follow.py PLAN.json
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.spatial import cKDTree

from convnav.planfile import read_plan
from convnav.simulate import simulate
from validation.swarm import FAST_TIMESTEP_S, Sensing, SwarmOptions, at_timestep, rollout


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("plan")
    args = ap.parse_args()
    plan = read_plan(args.plan)
    hill = plan.build_hill()
    kin = simulate(plan, hill, particles=3, keep_trajectories=True)
    assert kin.trajectories is not None
    tree = cKDTree(kin.trajectories.nominal)
    print(f"{args.plan}: path {kin.path_length:.0f}, kinematic end {kin.end.round(2)}")
    for sensing in (Sensing.ONBOARD, Sensing.EXACT):
        o = at_timestep(SwarmOptions(particles=3, sensing=sensing), FAST_TIMESTEP_S)
        r = rollout(plan, hill, o)
        path = r.paths[:, 0]
        off, _ = tree.query(path)
        end = float(np.linalg.norm(r.end - kin.end))
        print(f"sensing {sensing.value}: nominal end {end:.2f} from the kinematic end "
              f"({100 * end / kin.path_length:.2f}% of the path); invalid {r.invalid or 'none'}")
        for frac in np.linspace(0.1, 1.0, 10):
            i = min(int(frac * (len(path) - 1)), len(path) - 1)
            slope = float(np.degrees(np.arctan(np.linalg.norm(hill.gradient(path[i])))))
            print(f"  {frac:.0%} of the run: {off[i]:7.1f} off the kinematic path, slope "
                  f"{slope:4.1f} deg")


if __name__ == "__main__":
    main()
