"""``python -m validation``: headless physics rollouts of convnav plans.

    python -m validation compare|rollout PLAN.json [--particles N] [--json] ...
    python -m validation record PLAN.json --out logs/NAME.rrd
    python -m validation calibrate [--pairs K] [--out PATH]
    python -m validation experiment DIR [--methods m1,...|all] [--trials K]

``--help`` on each gives its flags with units, bounds and defaults, and the exit status
(``convnav.console.PHYSICS_EXITS``); docs/cli.md has them all.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from convnav.console import (
    EXIT_BAD_INPUT,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_ROBOTS_INVALID,
    PHYSICS_EXITS,
    Parser,
    finite_number,
    flag_names,
    subparsers,
)
from convnav.errors import ConvnavError
from validation.commands import (
    calibrate_command,
    experiment_command,
    fmt,
    record_command,
    resolution,
    timestep_of,
)
from validation.imperfections import FLAG_UNITS, add_flags, dumps, flag_of, from_args
from validation.robustness import add_robustness_parser, robustness_command

PARTICLES_HELP = "robots besides the nominal (40; 3 to 1000)"
THREADS_HELP = "MuJoCo stepping threads (2; at most 256)"
SPEED_HELP = ("speed of the plan's fastest segment [m/s] (0.15 on the paper hill, 0.5 on a "
              "DEM; in [0.01, 2])")
TIMESTEP_HELP = ("physics time step [s], dividing the 10 ms control period (0.00125; 0.005 "
                 "runs ~3x faster and resolves less)")


# Option fields whose flag is spelled otherwise (the rest become --field-name).
ALIASES = {"target_speed_mps": "--speed", "settle_s": "--settle",
           **{name: flag_of(name) for name in FLAG_UNITS}}


def build_parser() -> argparse.ArgumentParser:
    """The ``python -m validation`` argument parser (compare, rollout, record)."""
    import mujoco

    from convnav import __version__

    parser = Parser(prog="python -m validation",
                    description="MuJoCo physics validation of convnav plans",
                    exits=PHYSICS_EXITS)
    parser.add_argument("--version", action="version",
                        version=f"validation (convnav {__version__}, mujoco {mujoco.__version__})")
    sub = subparsers(parser, dest="command", required=True)
    for name, text in (("compare", "kinematic and physics figures side by side"),
                       ("rollout", "the physics swarm alone")):
        p = sub.add_parser(name, help=text)
        p.add_argument("plan", help="a convnav-plan/1 file")
        p.add_argument("--particles", type=int, default=40, help=PARTICLES_HELP)
        p.add_argument("--settle", type=finite_number, default=None,
                       help="time the robots rest, wheels held, before the plan [s] (1.0; "
                            "in [0, 60])")
        p.add_argument("--speed", type=finite_number, default=None, help=SPEED_HELP)
        p.add_argument("--threads", type=int, default=2, help=THREADS_HELP)
        p.add_argument("--timestep", type=finite_number, default=None,
                       help=TIMESTEP_HELP)
        p.add_argument("--sensing", choices=("onboard", "exact"), default="onboard",
                       help="onboard: slope from the robots' tilt (default); exact: "
                            "diagnostic, the analytic gradient at the true position")
        p.add_argument("--json", action="store_true", help="print one JSON object")
        add_flags(p)
        if name == "compare":
            p.add_argument("--record", default=None, metavar="PATH",
                           help="write a rerun recording (.rrd) of the comparison")
            p.add_argument("--figure", default=None, metavar="PATH",
                           help="draw a static figure (.png): relief, the plan, the robots' "
                                "paths and both end clouds")
            p.add_argument("--calibration", default=None, metavar="PATH",
                           help="resolution floors to judge against (default: the "
                                "package's validation/calibration.json)")
    cal = sub.add_parser("calibrate", help="measure the resolution floor of a configuration",
                         description="Measure the physics resolution floor for the default "
                                     "(or given) configuration and store it in the "
                                     "calibration file (see validation/calibrate.py).")
    cal.add_argument("--particles", type=int, default=40, help=PARTICLES_HELP)
    cal.add_argument("--threads", type=int, default=2, help=THREADS_HELP)
    cal.add_argument("--timestep", type=finite_number, default=None,
                     help=TIMESTEP_HELP)
    cal.add_argument("--pairs", type=int, default=3000,
                     help="seeded start/goal pairs searched for saturated plans, at most "
                          "(3000; it stops once it has enough plans; more pairs extend the "
                          "same list, so a journal resumes with a larger --pairs)")
    cal.add_argument("--seed", type=int, default=11, help="seed of the pairs (11)")
    cal.add_argument("--threshold", type=finite_number, default=None,
                     help="kinematic log E_a at or below which a plan counts as saturated "
                          "(-8)")
    cal.add_argument("--max-plans", type=int, default=None,
                     help="saturated plans rolled out, at most (100; it stops earlier once "
                          "the floor's 95%% interval is +-0.15)")
    cal.add_argument("--out", default=None, metavar="PATH",
                     help="calibration file (default: validation/calibration.json)")
    cal.add_argument("--hill", default=None, metavar="SPEC.json",
                     help="the hill to calibrate on: a JSON file holding a plan file's hill "
                          "object, e.g. a DEM (default: the paper hill)")
    cal.add_argument("--journal", default=None, metavar="PATH",
                     help="the attempts' journal (JSON lines), replayed when the same "
                          "command runs again, so a stopped calibration resumes (default: "
                          "logs/calibrate-<digest of the configuration and options>.jsonl)")
    exp = sub.add_parser("experiment", help="re-test a convnav experiment folder in physics",
                         description="One swarm rollout per successful plan of DIR (written "
                                     "by convnav experiment); writes DIR/physics/ (physics.csv, "
                                     "table.md, summary.json, figures/). Resumable.")
    exp.add_argument("dir", help="a folder written by convnav experiment")
    exp.add_argument("--methods", default="all",
                     help="comma-separated method names, or all (default: every method of "
                          "DIR)")
    exp.add_argument("--trials", type=int, default=None,
                     help="the first K trials (default: all of DIR's)")
    exp.add_argument("--particles", type=int, default=40, help=PARTICLES_HELP)
    exp.add_argument("--jobs", type=int, default=1, help="worker processes (1; at most 256)")
    exp.add_argument("--threads", type=int, default=2, help=THREADS_HELP)
    exp.add_argument("--timestep", type=finite_number, default=None,
                     help=TIMESTEP_HELP)
    exp.add_argument("--speed", type=finite_number, default=None, help=SPEED_HELP)
    exp.add_argument("--executor", choices=["process", "dask"], default="process",
                     help="process: local worker processes (default); dask: a Dask cluster")
    exp.add_argument("--scheduler", default=None,
                     help="dask scheduler address, e.g. tcp://host:8786")
    exp.add_argument("--calibration", default=None, metavar="PATH",
                     help="resolution floors (default: validation/calibration.json)")
    rec = sub.add_parser("record", help="a rerun recording of the kinematic simulation")
    rec.add_argument("plan", help="a convnav-plan/1 file")
    rec.add_argument("--out", required=True, metavar="PATH", help="the recording (.rrd)")
    rec.add_argument("--particles", type=int, default=40,
                     help="particles on the uncertainty circle (40; at most 10000)")
    rec.add_argument("--rtol", type=finite_number, default=1e-8,
                     help="integrator relative tolerance (1e-8)")
    add_robustness_parser(sub)
    return parser


def _options(args: argparse.Namespace) -> Any:
    from dataclasses import replace

    from validation.swarm import SwarmOptions

    o = SwarmOptions()
    changes: dict[str, Any] = {"particles": args.particles, "threads": args.threads,
                               "sensing": args.sensing, "imperfections": from_args(args)}
    if args.settle is not None:
        changes["settle_s"] = args.settle
    if args.speed is not None:
        changes["target_speed_mps"] = args.speed
    return timestep_of(replace(o, **changes), args)


def _rollout(args: argparse.Namespace) -> int:
    from convnav.planfile import read_plan
    from validation.swarm import rollout

    plan = read_plan(args.plan)
    options = _options(args)
    res = rollout(plan, plan.build_hill(), options)
    if args.json:
        print(json.dumps({"E_a": res.E_a, "E_m": res.E_m, "end": res.end.tolist(),
                          "goal_reached": res.goal_reached,
                          "realtime_factor": res.realtime_factor,
                          "invalid_robots": res.invalid, "time_scale": res.time_scale,
                          "sensing": options.sensing,
                          "imperfections": options.imperfections.to_json()}))
    else:
        print(f"physics  {args.plan}: {options.particles} robots + nominal, "
              f"time scale {res.time_scale:.3g}, {res.simulated_s:.1f} s simulated at "
              f"{res.realtime_factor:.1f}x real time"
              + ("" if options.imperfections.ideal else
                 f"; imperfections {dumps(options.imperfections)}"))
        print(f"log E_a {fmt(res.log_E_a)}  log E_m {fmt(res.log_E_m)}  goal reached "
              f"{res.goal_reached}  end [{res.end[0]:.5f}, {res.end[1]:.5f}]")
        for line in res.invalid:
            print(f"invalid robot {line}")
    return EXIT_OK if res.valid else EXIT_ROBOTS_INVALID


def _compare(args: argparse.Namespace) -> int:
    from convnav.planfile import read_plan
    from validation.compare import compare

    plan = read_plan(args.plan)
    hill = plan.build_hill()
    if args.record is not None:
        from validation.record import check_record_path

        check_record_path(args.record)
    if args.figure is not None:
        from validation.figure import check_figure_path

        check_figure_path(args.figure)
    options = _options(args).for_hill(hill)
    floor = resolution(options, args.calibration, hill, plan.radius)
    cmp = compare(plan, hill, options, resolution=floor)
    if args.record is not None:
        from validation.record import record_comparison

        record_comparison(cmp, hill, args.record)
    if args.figure is not None:
        from validation.figure import draw_comparison

        draw_comparison(cmp, hill, args.figure)
    imp = options.imperfections
    noisy = None
    if imp.heading_noise_deg or imp.heading_walk_deg or imp.heading_bias_deg:
        from validation.noisy import noisy_kinematic

        noisy = noisy_kinematic(plan, hill, imp, cmp.physics.time_scale,
                                particles=args.particles, gains=options.gains)
    on_truth = None
    if imp.map_relief_m:
        from convnav.simulate import simulate
        from validation.imperfections import perturbed_terrain, true_hill
        from validation.terrain import build_terrain

        truth = true_hill(perturbed_terrain(build_terrain(hill, options.terrain), imp))
        on_truth = simulate(plan, truth, particles=args.particles)
    if args.json:
        out = cmp.summary()
        if on_truth is not None:
            out["kinematic_on_true_terrain"] = {"log_E_a": on_truth.log_E_a,
                                                "log_E_m": on_truth.log_E_m,
                                                "end": on_truth.end.tolist()}
        if not imp.ideal:
            out["imperfections"] = imp.to_json()
        if noisy is not None:
            out["noisy_kinematic"] = {"median_log_E_a": noisy.median_log_E_a,
                                      "log_E_a": noisy.log_E_a.tolist(),
                                      "log_E_m": noisy.log_E_m.tolist()}
        print(json.dumps(out))
    else:
        if not imp.ideal:
            print(f"imperfections {dumps(imp)}")
        if on_truth is not None:
            print(f"kinematic on the true terrain (the map's error included): log E_a "
                  f"{on_truth.log_E_a:+.4f}, log E_m {on_truth.log_E_m:+.4f}, end "
                  f"[{on_truth.end[0]:.5f}, {on_truth.end[1]:.5f}]")
        if noisy is not None:
            lo, hi = np.percentile(noisy.log_E_a, [10, 90])
            print(f"kinematic with the same heading errors: median log E_a "
                  f"{noisy.median_log_E_a:+.4f} (10-90% {lo:+.3f} to {hi:+.3f} over "
                  f"{noisy.log_E_a.size} realizations)")
        k, p = cmp.kinematic, cmp.physics
        print(f"plan {args.plan} ({plan.method or 'unknown method'}, {len(plan.segments)} "
              f"segments), {args.particles} particles"
              + (", exact slope (diagnostic)" if args.sensing == "exact" else ""))
        print(f"{'':10} {'log E_a':>9} {'log E_m':>9} {'goal':>5}  end")
        for label, r in (("kinematic", k), ("physics", p)):
            print(f"{label:10} {fmt(r.log_E_a):>9} {fmt(r.log_E_m):>9} "
                  f"{r.goal_reached!s:>5}  [{r.end[0]:.5f}, {r.end[1]:.5f}]")
        if k.stalled:
            print(f"kinematic: {len(k.stalled)} of {args.particles} particles stopped before the "
                  f"end (flat ground or the map's edge), so the hull, not the plan's contraction,"
                  f" sets E_a; linearized along the nominal: log E_a "
                  f"{fmt(k.linearized.log_E_a)}, "
                  f"log E_m {fmt(math.log(k.linearized.E_m))}")
        if p.stopped:
            print("physics: robots stopped on flat ground for good: "
                  + ", ".join("nominal" if j == 0 else str(j) for j in p.stopped))
        d = cmp.end_differences
        print(f"delta      {fmt(cmp.delta_log_E_a):>9} {fmt(cmp.delta_log_E_m):>9}"
              f"        nominal end {cmp.nominal_end_difference:.4g}; particles median "
              f"{float(np.median(d)):.4g}, max {float(d.max()):.4g}")
        print(f"physics ran at {p.realtime_factor:.1f}x real time (time scale "
              f"{p.time_scale:.3g}); invalid robots: {', '.join(p.invalid) or 'none'}")
        print(_verdict_line(cmp))
        if args.record is not None:
            print(f"recording written to {args.record} (open with: rerun {args.record})")
    return EXIT_OK if cmp.physics.valid else EXIT_ROBOTS_INVALID


def _verdict_line(cmp: Any) -> str:
    """The human-readable verdict with the numbers behind it."""
    from validation.verdict import TOLERANCE, Verdict

    floor_text = cmp.resolution.text()
    why = {
        Verdict.AGREES: f"|d log E_a| {abs(cmp.delta_log_E_a):.3f} and |d log E_m| "
                        f"{abs(cmp.delta_log_E_m):.3f} are within {TOLERANCE}",
        Verdict.BELOW_RESOLUTION: f"the kinematic log E_a {cmp.kinematic.log_E_a:+.3f} is "
                                  f"below the floor and physics reaches it "
                                  f"({cmp.physics.log_E_a:+.3f} <= {floor_text} + "
                                  f"{TOLERANCE}); physics confirms the convergence down to "
                                  "what it can resolve",
        Verdict.DISAGREES: f"d log E_a {fmt(cmp.delta_log_E_a)}, d log E_m "
                           f"{fmt(cmp.delta_log_E_m)}, kinematic log E_a "
                           f"{fmt(cmp.kinematic.log_E_a)}, physics "
                           f"{fmt(cmp.physics.log_E_a)}",
    }[cmp.verdict]
    near = ("; near the floor: the verdict would change with the floor inside its "
            "interval" if cmp.near_floor else "")
    follow = ("" if cmp.nominal_followed else "; the nominal robot did not follow its plan "
              f"(it ended {cmp.nominal_end_difference:.4g} from the kinematic end, more than "
              "the goal half width and 2% of the path)")
    return (f"verdict    {cmp.verdict.value}: {why}{follow}{near} ({floor_text}; "
            f"{cmp.resolution.source})")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    parser = build_parser()
    args: argparse.Namespace | None = None
    try:
        args = parser.parse_args(argv)
        from convnav.ccache import check_cache_environment

        check_cache_environment()  # before any work: no code from a cache others can write
        handler = {"compare": _compare, "rollout": _rollout, "record": record_command,
                   "calibrate": calibrate_command, "experiment": experiment_command,
                   "robustness": robustness_command}[args.command]
        return handler(args)
    except ConvnavError as exc:
        print(f"python -m validation: error: {flag_names(str(exc), parser, ALIASES)}",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # the reader went away (e.g. `| head`): nothing left to say
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except KeyboardInterrupt:
        kept = getattr(args, "command", None) in ("experiment", "calibrate")
        print("python -m validation: interrupted; " + (
            "finished rollouts are kept (run again to resume)"
            if getattr(args, "command", None) == "experiment" else
            "the finished attempts are in the journal (run the same command to resume)"
            if kept
            else "nothing was written"), file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
