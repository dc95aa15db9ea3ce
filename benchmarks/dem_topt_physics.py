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
robot's slope limit (``--count K``: stop after K of them). ``--radius no-stop`` compares
each plan at the largest uncertainty radius of the halving series R, R/2, ... R/2^MAX_HALVINGS
(R the plan's own) at which none of ``convnav simulate``'s default 40 kinematic particles
stops on flat ground: chosen from the kinematic model alone, before any physics, so that the
cloud's figure measures the plan's contraction and not where particles land on flat ground
(docs/hills.md); the compared copy is written beside the plan as ``NAME_rK.json``. Runs are
long: a 2 km plan takes 6-15 minutes on 2 cores at 1.25 ms.

    .venv/bin/python benchmarks/dem_topt_physics.py [--method m1] [--pairs 8] [--out DIR]
        [--timestep 0.00125] [--first 0] [--max-log-em X] [--count K] [--radius no-stop]
        [--threads N]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np

from convnav.dem import jacksboro_spec
from convnav.hill import Hill, hill_from_spec
from convnav.methods import plan_method
from convnav.plan import Plan
from convnav.plancmd import load_hill
from convnav.planfile import read_plan, write_plan
from convnav.simulate import SimulationError, simulate
from convnav.trials import experiment_pairs
from validation.swarm import DEFAULT_TIMESTEP_S

CROP = [20, 71, 220, 271]
MAX_HALVINGS = 8


def no_stop_radius(plan: Plan, hill: Hill) -> tuple[int, Plan] | None:
    """(k, the plan at radius R / 2^k) for the least k at which no particle of simulate's
    default swarm stops; None if every radius down to R / 2^MAX_HALVINGS stops some."""
    for k in range(MAX_HALVINGS + 1):
        trial = dataclasses.replace(plan, uncertainty_radius=plan.radius / 2 ** k)
        try:
            if not simulate(trial, hill).stalled:
                return k, trial
        except SimulationError:
            return None  # the nominal itself stops: no radius helps
    return None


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
    ap.add_argument("--radius", choices=["plan", "no-stop"], default="plan",
                    help="the plan's own uncertainty radius, or the largest of its halvings at "
                         "which no kinematic particle stops")
    ap.add_argument("--threads", type=int, default=2, help="compare's MuJoCo threads")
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
        compared, radius_note = path, ""
        if args.radius == "no-stop":
            found = no_stop_radius(plan, hill)
            if found is None:
                print(f"{args.method} pair {i}: not compared (particles stop at every radius "
                      f"down to 1/{2 ** MAX_HALVINGS} of the plan's)", flush=True)
                continue
            k, at_radius = found
            compared = out / f"{path.stem}_r{k}.json"
            write_plan(at_radius, compared)
            radius_note = f", radius {at_radius.radius:.2f} (1/{2 ** k} of the plan's)"
        run = subprocess.run([sys.executable, "-m", "validation", "compare", str(compared),
                              "--particles", str(args.particles), "--timestep",
                              str(args.timestep), "--threads", str(args.threads), "--json"],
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
              f", log E_m kinematic {math.log(r['kinematic']['E_m']):+.2f} physics "
              f"{math.log(r['physics']['E_m']):+.2f}, kinematic stopped "
              f"{r['kinematic']['stopped']} physics {r['physics']['stopped']}"
              f", verdict {r['verdict']}, invalid robots {len(r['invalid_robots'])}, "
              f"{sensitivity}{radius_note}", flush=True)
        done += 1
        if args.count is not None and done >= args.count:
            break


if __name__ == "__main__":
    main()
