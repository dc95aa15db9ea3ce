"""The ``convnav`` command line: thin argument parsing over the library.

    convnav simulate PLAN.json [--particles N] [--rtol R] [--json]
    convnav plan --method shortest|topt|m1|m2|m5|m8|m9 --start X Y --goal X Y --out PLAN.json
                 [--mode none|dm|da] [--p-min P --p-max P | --p-fixed P]
                 [--backend ipopt|scp|slsqp] [--transcription exact|euler] [--init PLAN.json]
                 [--n N] [--dt DT] [--json]
    convnav plan --method kd-rrt|b-rrt|cr-rrt|b-rrt-star|cr-rrt-star|m3|m4|m6|m7|m10|m11|
                          m4b|m7b|m11b
                 --start X Y --goal X Y --out PLAN.json [--constraint dm|da] [--bias B]
                 [--action-size A] [--rewire-radius R] [--candidates C] [--seed S]
                 [--max-iter N] [--time-limit T] [--p-min P --p-max P | --p-fixed P] [--json]
    convnav experiment --trials 200 --seed 0 --methods m1,...|all --jobs J --out DIR
                 [--executor process|dask --scheduler ADDRESS] [--no-extras] [--no-figures]
    convnav figures DIR

Exit status: 0 on success, 1 when a planner ends without a feasible plan (its status is
printed and nothing is written), 2 on bad input (one line on stderr, no traceback). A
rerun recording of a simulation is the testbed's: ``python -m validation record``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from convnav.console import (
    EXIT_BAD_INPUT,
    EXIT_INTERRUPTED,
    EXIT_NOT_FOUND,
    EXIT_OK,
    PLAN_EXITS,
    Parser,
    Progress,
    UsageError,
    flag_names,
    subparsers,
)
from convnav.console import finite_number as _finite
from convnav.errors import ConvnavError, json_number
from convnav.experiment.config import MAX_JOBS, MAX_TRIALS
from convnav.plancmd import add_plan_parser, run_plan
from convnav.simulate import MAX_PARTICLES


def build_parser() -> argparse.ArgumentParser:
    """The ``convnav`` argument parser (subcommands simulate, plan, experiment, figures)."""
    from convnav import __version__

    parser = Parser(prog="convnav", description="Optimally convergent trajectories for a "
                    "slope-sensing robot: plan, simulate, run the paper's experiment.",
                    exits=PLAN_EXITS)
    parser.add_argument("--version", action="version", version=f"convnav {__version__}")
    sub = subparsers(parser, dest="command", required=True)
    sub.add_parser("methods", help="list every method (m1-m11 and the extensions)",
                   description="Every method name --method and --methods accept, with its "
                               "planner, constraint and power bounds; 'all' means the "
                               "paper's m1-m11.")

    sim = sub.add_parser("simulate", help="kinematic particle simulation of a plan")
    sim.add_argument("plan", help="a convnav-plan/1 file")
    sim.add_argument("--particles", type=int, default=40,
                     help=f"particles on the circle (40; at most {MAX_PARTICLES})")
    sim.add_argument("--rtol", type=_finite, default=1e-8,
                     help="integrator relative tolerance (1e-8; in (0, 1e-2])")
    sim.add_argument("--json", action="store_true", help="print one JSON object")

    add_plan_parser(sub)

    exp = sub.add_parser("experiment", help="the paper's experiment: methods over random trials",
                         description="Run (or resume) methods m1-m11 over seeded random "
                                     "start/goal pairs; writes trials.csv, plans/, table1.md, "
                                     "table2.md, significance.md, summary.json and figures/.")
    exp.add_argument("--trials", type=int, default=200,
                     help=f"random trials (200; at most {MAX_TRIALS})")
    exp.add_argument("--seed", type=int, default=0, help="seed of the trial pairs (0)")
    exp.add_argument("--methods", default="all",
                     help="comma-separated names (convnav methods lists them); all (the "
                          "default) is the paper's m1-m11, and all,m2e,... adds extensions")
    exp.add_argument("--jobs", type=int, default=1,
                     help=f"worker processes (1; at most {MAX_JOBS})")
    exp.add_argument("--out", required=True, help="output folder DIR")
    exp.add_argument("--executor", choices=["process", "dask"], default="process",
                     help="process: local worker processes (default); dask: a Dask cluster")
    exp.add_argument("--scheduler", default=None,
                     help="dask scheduler address, e.g. tcp://host:8786 (required with "
                          "--executor dask)")
    exp.add_argument("--no-extras", action="store_true",
                     help="skip the path-weight sweep (price-of-convergence figure) and the "
                          "extra B-RRT runs of Fig. 2")
    exp.add_argument("--no-figures", action="store_true", help="do not draw figures/")
    exp.add_argument("--hill", default=None, metavar="SPEC.json",
                     help="the hill: a JSON file holding a plan file's hill object, e.g. a "
                          'DEM {"kind": "dem", ...} (default: the paper hill). Off the paper '
                          "hill, pairs are drawn on usable ground, 0.3-0.8 of the map's "
                          "smaller side apart (convnav.trials)")
    exp.add_argument("--distance", type=float, nargs=2, default=None, metavar=("LOW", "HIGH"),
                     help="off the paper hill: the pairs' distance range, fractions of the "
                          "map's smaller side (0.3 0.8)")
    fig = sub.add_parser("figures", help="redraw DIR/figures/ from a stored experiment")
    fig.add_argument("dir", help="an experiment folder")
    return parser


def _simulate(args: argparse.Namespace) -> int:
    from convnav.flat import max_slope
    from convnav.metrics import acceleration_cost
    from convnav.planfile import read_plan
    from convnav.simulate import simulate

    plan = read_plan(args.plan)
    hill = plan.build_hill()
    res = simulate(plan, hill, particles=args.particles, rtol=args.rtol)
    j_accel = acceleration_cost(plan, res.boundaries, hill)
    ceiling = max_slope(hill)
    limit = None if ceiling is None else math.degrees(math.atan(ceiling))
    traversable = None if ceiling is None else bool(res.path_max_slope <= ceiling)
    if args.json:
        out: dict[str, Any] = {
            "E_a": json_number(res.E_a),
            "E_m": json_number(res.E_m),
            "log_E_a": json_number(res.log_E_a),
            "log_E_m": json_number(res.log_E_m),
            "J_accel": j_accel,
            "goal_reached": res.goal_reached,
            "end": res.end.tolist(),
            "path_length": res.path_length,
            "linearized": {"E_a": res.linearized.E_a, "E_m": res.linearized.E_m},
            "path_max_D_m": json_number(res.path_max_D_m),
            "path_contracting": res.path_contracting,
            "path_contraction": res.path_contraction,
            "path_D_m_bound": json_number(res.path_D_m_bound),
            "path_max_slope_deg": json_number(res.path_max_slope_deg),
            "traversable": traversable,
            "stalled": [{"particle": st.particle, "t": st.time, "point": list(st.point),
                         "reason": st.reason} for st in res.stalled],
        }
        print(json.dumps(out))
    else:
        print(f"plan         {args.plan} ({plan.method or 'unknown method'}, "
              f"{len(plan.segments)} segments)")
        print(f"E_a          {res.E_a:.6g}   (log {res.log_E_a:+.4f}; "
              f"linearized {res.linearized.E_a:.6g})")
        print(f"E_m          {res.E_m:.6g}   (log {res.log_E_m:+.4f}; "
              f"linearized {res.linearized.E_m:.6g})")
        print(f"J_accel      {j_accel:.6g}")
        print(f"path length  {res.path_length:.6g}")
        print(f"goal_reached {res.goal_reached}")
        print(f"path max D_m {res.path_max_D_m:.6g} 1/s sampled; D_m < 0 along the whole "
              f"path: {res.path_contraction.replace('_', ' ')}"
              + (f" (bound {res.path_D_m_bound:.3g} 1/s between samples)"
                 if res.path_contracting else ""))
        print(f"end          [{res.end[0]:.6f}, {res.end[1]:.6f}]")
        if limit is None:  # an abstract hill: its slope has no physical angle
            print(f"steepest     |grad h| {res.path_max_slope:.3g} on the path (an abstract "
                  "hill: no slope limit)")
        else:
            print(f"steepest     {res.path_max_slope_deg:.1f} deg on the path (the robot "
                  f"drives up to {limit:.1f} deg: "
                  + ("traversable)" if traversable else "crosses steeper ground)"))
        if res.stalled:
            why = {r: sum(st.reason == r for st in res.stalled) for r in ("flat", "off_map")}
            print(f"stopped      {len(res.stalled)} of {args.particles} particles "
                  f"({why['flat']} on flat ground, {why['off_map']} at the map's edge)")
    return EXIT_OK


def _experiment(args: argparse.Namespace) -> int:
    from convnav.atomic import check_output_folder
    from convnav.experiment import (
        ExperimentConfig,
        experiment_units,
        parse_methods,
        progress_group,
        run_experiment,
    )
    from convnav.plancmd import load_hill

    check_output_folder(args.out)
    hill = None if args.hill is None else load_hill(args.hill).spec()
    config = ExperimentConfig(trials=args.trials, seed=args.seed,
                              methods=parse_methods(args.methods), extras=not args.no_extras,
                              hill=hill, distance=None if args.distance is None
                              else tuple(args.distance))
    totals: dict[str, int] = {}
    for unit in experiment_units(config):
        totals[progress_group(unit)] = totals.get(progress_group(unit), 0) + 1
    bar = Progress(totals)
    summary = run_experiment(config, args.out, jobs=args.jobs, executor=args.executor,
                             scheduler=args.scheduler,
                             on_unit=lambda u, row, fresh: bar.update(
                                 progress_group(u), bool(row["success"]), fresh))
    bar.close()
    if not args.no_figures:
        from convnav.figures import draw_all

        draw_all(args.out)
    for m, r in summary["table1"].items():
        pct = "n/a" if r["success_pct"] is None else f"{r['success_pct']:.1f}%"
        ea = r["log_Ea"]["mean"]
        print(f"{m:4} success {pct:>6} ({r['successes']}/{r['trials']}), mean log E_a "
              f"{'n/a' if ea is None else format(ea, '+.3f')}")
    print(f"wrote {args.out}/trials.csv, table1.md, table2.md, significance.md, summary.json"
          f"{'' if args.no_figures else ', figures/'} ({summary['wall_s_last_run']:.0f} s)")
    return EXIT_OK


def _methods(args: argparse.Namespace) -> int:
    from convnav.methods import EXTRA_METHODS, METHODS, describe_method

    print("the paper's methods (--methods all):")
    for name in METHODS:
        print(f"  {name:9} {describe_method(name)}")
    print("beyond the paper (name them to run them):")
    for name in (*EXTRA_METHODS, "straight"):
        print(f"  {name:9} {describe_method(name)}")
    return EXIT_OK


def _figures_cmd(args: argparse.Namespace) -> int:
    from convnav.figures import draw_all

    for path in draw_all(args.dir):
        print(f"wrote {path}")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    parser = build_parser()
    args: argparse.Namespace | None = None
    try:
        args = parser.parse_args(argv)
        from convnav.ccache import check_cache_environment

        check_cache_environment()  # before any work: no code from a cache others can write
        handler = {"methods": _methods, "simulate": _simulate, "plan": run_plan,
                   "experiment": _experiment, "figures": _figures_cmd}[args.command]
        return handler(args)
    except ConvnavError as exc:
        prog = exc.prog if isinstance(exc, UsageError) and exc.prog else "convnav"
        print(f"{prog}: error: {flag_names(str(exc), parser)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # the reader went away (e.g. `| head`): nothing left to say
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except BrokenProcessPool:  # a worker killed from outside, the system's OOM killer above all
        print("convnav: error: a worker process died (killed by the system: out of memory?); "
              "finished work is kept, and the experiment resumes when run again with the same "
              "arguments (fewer --jobs need less memory)", file=sys.stderr)
        return EXIT_NOT_FOUND
    except KeyboardInterrupt:
        note = (" (an experiment resumes when run again with the same arguments)"
                if getattr(args, "command", None) == "experiment" else "")
        print(f"convnav: interrupted; finished work is kept{note}", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
