"""Physics on T-OPT plans of a real DEM: does the nominal robot end where the kinematic one does?

For each of the first --pairs experiment pairs (``convnav.trials.experiment_pairs``, seed 0)
of the DEM (matplotlib's Jacksboro crop unless --hill SPEC.json), plans --method with
``convnav.methods.plan_method``, writes the plan to --out, and compares it in physics
(``python -m validation compare PLAN --particles P --timestep T --json``; T is the default
1.25 ms step: at 5 ms the chassis pitches 0.06 deg while driving, which gentle DEM ground
turns into degrees of heading error, ``benchmarks/pitch_bias.py``). A plan already in
--out is reused, not planned again. One row per plan: path length, the nominal robot's end
against the kinematic end (in metres and as a share of the path; the issue's target is 2%),
kinematic and physics log E_a, the verdict and the robots that went invalid, beside the
plan's sensitivity: the linearized log E_m along the nominal path (how much a small
error of the robot grows by the end) and the steepest slope it crosses. ``--max-log-em X``
compares only the plans whose linearized log E_m is at most X and that stay within the
robot's slope limit (``--count K``: stop after K of them). Runs are long: a 2 km plan
takes 6-15 minutes on 2 cores at 1.25 ms.

    .venv/bin/python benchmarks/dem_topt_physics.py [--method m1] [--pairs 8] [--out DIR]
        [--timestep 0.00125] [--first 0] [--max-log-em X] [--count K]
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np

from convnav.dem import jacksboro_spec
from convnav.hill import hill_from_spec
from convnav.methods import plan_method
from convnav.plancmd import load_hill
from convnav.planfile import read_plan, write_plan
from convnav.simulate import SimulationError, simulate
from convnav.trials import experiment_pairs
from validation.swarm import DEFAULT_TIMESTEP_S

CROP = [20, 71, 220, 271]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", default="m1")
    ap.add_argument("--pairs", type=int, default=8)
    ap.add_argument("--particles", type=int, default=4)
    ap.add_argument("--hill", default=None)
    ap.add_argument("--out", default="dem_topt_physics")
    ap.add_argument("--timestep", type=float, default=DEFAULT_TIMESTEP_S)
    ap.add_argument("--first", type=int, default=0, help="the first pair to run")
    ap.add_argument("--max-log-em", type=float, default=None,
                    help="compare only plans whose linearized log E_m is at most this and "
                         "that stay within the robot's slope limit")
    ap.add_argument("--count", type=int, default=None, help="stop after this many compared")
    args = ap.parse_args()
    done = 0
    hill = load_hill(args.hill) if args.hill else hill_from_spec(jacksboro_spec(CROP))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for i, (start, goal) in enumerate(experiment_pairs(hill, args.pairs, seed=0)):
        if i < args.first:
            continue
        path = out / f"{args.method}_{i:02d}.json"
        if path.exists():
            plan = read_plan(path)
        else:
            res = plan_method(args.method, hill, start, goal, seed=i)
            if not res.success or res.plan is None:
                print(f"{args.method} pair {i}: no plan ({res.status})", flush=True)
                continue
            plan = res.plan
            write_plan(plan, path)
        try:
            kin = simulate(plan, hill, particles=3)
        except SimulationError as exc:
            print(f"{args.method} pair {i}: the plan's robot stops ({exc})", flush=True)
            continue
        log_em = math.log(kin.linearized.E_m)
        limit = getattr(hill, "max_slope", None)
        steep = limit is not None and kin.path_max_slope > limit
        sensitivity = (f"linearized log E_m {log_em:+.2f}, steepest "
                       f"{kin.path_max_slope_deg:.1f} deg")
        if args.max_log_em is not None and (log_em > args.max_log_em or steep):
            print(f"{args.method} pair {i}: not compared ({sensitivity})", flush=True)
            continue
        run = subprocess.run([sys.executable, "-m", "validation", "compare", str(path),
                              "--particles", str(args.particles), "--timestep",
                              str(args.timestep), "--json"],
                             capture_output=True, text=True, check=False)
        if not run.stdout.strip():
            print(f"{args.method} pair {i}: compare failed: {run.stderr.strip()[-200:]}")
            continue
        r = json.loads(run.stdout)
        wp = plan.waypoints
        length = float(np.linalg.norm(np.diff(wp, axis=0), axis=1).sum()) if wp is not None \
            else math.nan
        d = float(r["nominal_end_difference"])
        print(f"{args.method} pair {i}: path {length:.0f} m, nominal end {d:.1f} m from the "
              f"kinematic ({100 * d / length:.2f}%), log E_a kinematic "
              f"{math.log(r['kinematic']['E_a']):+.2f} physics {math.log(r['physics']['E_a']):+.2f}"
              f", verdict {r['verdict']}, invalid robots {len(r['invalid_robots'])}, "
              f"{sensitivity}", flush=True)
        done += 1
        if args.count is not None and done >= args.count:
            break


if __name__ == "__main__":
    main()
