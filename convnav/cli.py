"""The ``convnav`` command line: thin argument parsing over the library.

    convnav simulate PLAN.json [--particles N] [--rtol R] [--json]
    convnav plan --method shortest|topt|m1|m2|m5|m8|m9 --start X Y --goal X Y --out PLAN.json
                 [--mode none|dm|da] [--p-min P --p-max P | --p-fixed P]
                 [--backend ipopt|scp|slsqp] [--transcription exact|euler] [--init PLAN.json]
                 [--n N] [--dt DT] [--json]
    convnav plan --method kd-rrt|b-rrt|cr-rrt|b-rrt-star|cr-rrt-star|m3|m4|m6|m7|m10|m11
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
import sys
from collections.abc import Sequence
from typing import Any

from convnav.console import (
    EXIT_BAD_INPUT,
    EXIT_INTERRUPTED,
    EXIT_NOT_FOUND,
    EXIT_OK,
    Parser,
    Progress,
    UsageError,
)
from convnav.console import finite_number as _finite
from convnav.errors import ConvnavError, json_number


def build_parser() -> argparse.ArgumentParser:
    """The ``convnav`` argument parser (subcommands simulate, plan, experiment, figures)."""
    parser = Parser(prog="convnav", description=__doc__.split("\n\n")[0] if __doc__ else None)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)

    sim = sub.add_parser("simulate", help="kinematic particle simulation of a plan")
    sim.add_argument("plan", help="a convnav-plan/1 file")
    sim.add_argument("--particles", type=int, default=40, help="particles on the circle (40)")
    sim.add_argument("--rtol", type=_finite, default=1e-8, help="integrator rtol (1e-8)")
    sim.add_argument("--json", action="store_true", help="print one JSON object")

    from convnav.planners.presets import RRT_DESCRIPTIONS, RRT_PLANNERS
    from convnav.topt.presets import TOPT_DESCRIPTIONS

    described = {**TOPT_DESCRIPTIONS, **RRT_DESCRIPTIONS}
    presets = "; ".join(f"{k}: {v}" for k, v in sorted(described.items(),
                                                       key=lambda kv: int(kv[0][1:])))
    plan = sub.add_parser(
        "plan", help="plan a trajectory and write it as convnav-plan/1",
        description="Plan on the paper hill. Methods: shortest (straight line to the goal "
                    "centre, p = 1), topt (trajectory optimization), kd-rrt, b-rrt, cr-rrt, "
                    "b-rrt-star, cr-rrt-star (the RRT family), and the paper's presets "
                    f"{presets}.")
    plan.add_argument("--method", required=True,
                      choices=["shortest", "topt", *RRT_PLANNERS, *sorted(
                          described, key=lambda k: int(k[1:]))],
                      help="planner or paper preset")
    plan.add_argument("--start", nargs=2, type=_finite, required=True, metavar=("X", "Y"))
    plan.add_argument("--goal", nargs=2, type=_finite, required=True, metavar=("X", "Y"))
    plan.add_argument("--out", required=True, help="where to write the plan")
    plan.add_argument("--n", type=int, default=None, help="waypoints N (50)")
    plan.add_argument("--dt", type=_finite, default=None, help="time step dt [s] (50)")
    plan.add_argument("--mode", choices=["none", "dm", "da"], default=None,
                      help="T-OPT constraint: none, D_m < 0 (22) or D_a < 0 (23)")
    plan.add_argument("--p-min", type=_finite, default=None, help="lower bound on p (0)")
    plan.add_argument("--p-max", type=_finite, default=None, help="upper bound on p (2)")
    plan.add_argument("--p-fixed", type=_finite, default=None, help="fix p (e.g. 1)")
    plan.add_argument("--backend", default="ipopt", help="ipopt (default), scp or slsqp")
    plan.add_argument("--transcription", default=None, help="exact (default) or euler")
    plan.add_argument("--init", default=None, help="initial guess: a plan file")
    rrt = plan.add_argument_group("RRT family")
    rrt.add_argument("--constraint", choices=["dm", "da"], default=None,
                     help="CR-RRT constraint: D_m < 0 (22) or D_a < 0 (23)")
    rrt.add_argument("--bias", type=_finite, default=None, help="bias b (1.5)")
    rrt.add_argument("--action-size", type=_finite, default=None, help="action size a")
    rrt.add_argument("--rewire-radius", type=_finite, default=None, help="rewire radius r")
    rrt.add_argument("--candidates", type=int, default=None, help="actions per extension (16)")
    rrt.add_argument("--seed", type=int, default=0, help="random seed (0)")
    rrt.add_argument("--max-iter", type=int, default=None, help="iteration budget")
    rrt.add_argument("--time-limit", type=_finite, default=None, help="time budget [s]")
    plan.add_argument("--json", action="store_true", help="print one JSON object")

    exp = sub.add_parser("experiment", help="the paper's experiment: methods over random trials",
                         description="Run (or resume) methods m1-m11 over seeded random "
                                     "start/goal pairs; writes trials.csv, plans/, table1.md, "
                                     "table2.md, significance.md, summary.json and figures/.")
    exp.add_argument("--trials", type=int, default=200, help="random trials (200)")
    exp.add_argument("--seed", type=int, default=0, help="seed of the trial pairs (0)")
    exp.add_argument("--methods", default="all", help="m1,m2,... or all (default)")
    exp.add_argument("--jobs", type=int, default=1, help="worker processes (1)")
    exp.add_argument("--out", required=True, help="output folder DIR")
    exp.add_argument("--executor", choices=["process", "dask"], default="process")
    exp.add_argument("--scheduler", default=None, help="dask scheduler address")
    exp.add_argument("--no-extras", action="store_true",
                     help="skip the path-weight sweep (price-of-convergence figure) and the "
                          "extra B-RRT runs of Fig. 2")
    exp.add_argument("--no-figures", action="store_true", help="do not draw figures/")
    fig = sub.add_parser("figures", help="redraw DIR/figures/ from a stored experiment")
    fig.add_argument("dir", help="an experiment folder")
    return parser


def _simulate(args: argparse.Namespace) -> int:
    from convnav.metrics import acceleration_cost
    from convnav.planfile import read_plan
    from convnav.simulate import simulate

    plan = read_plan(args.plan)
    hill = plan.build_hill()
    res = simulate(plan, hill, particles=args.particles, rtol=args.rtol)
    j_accel = acceleration_cost(plan, res.boundaries, hill)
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
        print(f"end          [{res.end[0]:.6f}, {res.end[1]:.6f}]")
    return EXIT_OK


def _grid(args: argparse.Namespace) -> Any:
    from convnav.discretization import Discretization

    kwargs: dict[str, Any] = {}
    if args.n is not None:
        kwargs["n"] = args.n
    if args.dt is not None:
        kwargs["dt"] = args.dt
    return Discretization(**kwargs)


def _topt_options(args: argparse.Namespace) -> Any:
    from dataclasses import replace

    from convnav.topt.presets import topt_preset
    from convnav.topt.problem import ToptOptions

    base = ToptOptions() if args.method == "topt" else topt_preset(args.method)
    changes: dict[str, Any] = {"grid": _grid(args)}
    if args.mode is not None:
        changes["mode"] = args.mode
    if args.transcription is not None:
        changes["transcription"] = args.transcription
    if args.p_fixed is not None:
        if args.p_min is not None or args.p_max is not None:
            raise UsageError("--p-fixed cannot be combined with --p-min/--p-max")
        changes["p_fixed"] = args.p_fixed
    elif args.p_min is not None or args.p_max is not None:
        changes["p_fixed"] = None
        if args.p_min is not None:
            changes["p_min"] = args.p_min
        if args.p_max is not None:
            changes["p_max"] = args.p_max
    return replace(base, **changes)


def _plan_metrics(plan: Any, hill: Any) -> dict[str, Any]:
    """The kinematic figures printed after planning (40 particles)."""
    from convnav.simulate import simulate

    res = simulate(plan, hill)
    return {"E_a": json_number(res.E_a), "E_m": json_number(res.E_m),
            "goal_reached": res.goal_reached, "path_length": res.path_length,
            "end": res.end.tolist()}


def _metrics_line(figs: dict[str, Any]) -> str:
    return (f"E_a {figs['E_a']:.4g}, E_m {figs['E_m']:.4g}, path length "
            f"{figs['path_length']:.4g}, goal reached {figs['goal_reached']}")


def _plan(args: argparse.Namespace) -> int:
    from convnav.hill import PaperHill
    from convnav.planfile import read_plan, write_plan
    from convnav.planners.shortest import straight_line_plan

    hill = PaperHill()
    if args.method == "shortest":
        plan = straight_line_plan(hill, args.start, args.goal, _grid(args))
        write_plan(plan, args.out)
        figs = _plan_metrics(plan, hill)
        if args.json:
            print(json.dumps({"status": "written", "objective": None, "solve_time_s": 0.0,
                              **{k: figs[k] for k in ("path_length", "E_a", "E_m",
                                                      "goal_reached")}}))
        else:
            print(f"wrote {args.out}: {plan.method}, {len(plan.segments)} segments; "
                  f"E_a {figs['E_a']:.4g}, E_m {figs['E_m']:.4g}, "
                  f"goal reached {figs['goal_reached']}")
        return EXIT_OK

    from convnav.planners.presets import RRT_PLANNERS, RRT_PRESETS

    if args.method in RRT_PLANNERS or args.method in RRT_PRESETS:
        return _plan_rrt(args, hill)

    from convnav.topt import Topt

    options = _topt_options(args)
    init = read_plan(args.init) if args.init is not None else None
    result = Topt(hill).solve(args.start, args.goal, options, backend=args.backend, init=init,
                              method=args.method)
    figs = _plan_metrics(result.plan, hill)
    out = {"status": result.status.value, "objective": result.objective,
           "solve_time_s": result.solve_time_s,
           **{k: figs[k] for k in ("path_length", "E_a", "E_m", "goal_reached")},
           "feasible": result.feasible, "iterations": result.iterations,
           "max_violation": result.max_violation, "terms": result.terms}
    if result.feasible:
        write_plan(result.plan, args.out)
    if args.json:
        print(json.dumps(out))
    elif result.feasible:
        print(f"wrote {args.out}: {args.method} ({options.mode.value}, {args.backend}), "
              f"status {result.status.value}, objective {result.objective:.6g}, "
              f"{result.iterations} iterations, {result.solve_time_s:.3f} s")
        print(_metrics_line(figs))
    else:
        print(f"no feasible plan: status {result.status.value} ({result.solver_status}), "
              f"max violation {result.max_violation:.3g}, {result.iterations} iterations, "
              f"{result.solve_time_s:.3f} s; nothing written to {args.out}")
    return EXIT_OK if result.feasible else EXIT_NOT_FOUND


def _rrt_options(args: argparse.Namespace) -> Any:
    from dataclasses import replace

    from convnav.planners.presets import RRT_PLANNERS, rrt_preset

    base = RRT_PLANNERS[args.method] if args.method in RRT_PLANNERS else rrt_preset(args.method)
    changes: dict[str, Any] = {}
    if args.constraint is not None:
        changes["constraint"] = args.constraint
    elif args.method == "cr-rrt" or args.method == "cr-rrt-star":
        changes["constraint"] = "da"
    for flag, name in (("bias", "bias"), ("action_size", "action_size"),
                       ("rewire_radius", "rewire_radius"), ("candidates", "candidates"),
                       ("max_iter", "max_iter"), ("time_limit", "time_limit")):
        if getattr(args, flag) is not None:
            changes[name] = getattr(args, flag)
    if args.p_fixed is not None:
        changes["p_fixed"] = args.p_fixed
    if args.p_min is not None:
        changes["p_min"] = args.p_min
    if args.p_max is not None:
        changes["p_max"] = args.p_max
    return replace(base, **changes)


def _plan_rrt(args: argparse.Namespace, hill: Any) -> int:
    from convnav.planfile import write_plan
    from convnav.planners.search import plan_rrt

    options = _rrt_options(args)
    res = plan_rrt(hill, args.start, args.goal, options, seed=args.seed, method=args.method)
    out: dict[str, Any] = {"found": res.found, "solve_time_s": res.solve_time_s,
                           "iterations": res.iterations, "tree_size": res.tree_size,
                           "path_length": None, "E_a": None, "E_m": None,
                           "goal_reached": False, "reason": res.reason}
    if res.plan is not None:
        write_plan(res.plan, args.out)
        figs = _plan_metrics(res.plan, hill)
        out.update({k: figs[k] for k in ("path_length", "E_a", "E_m", "goal_reached")})
    if args.json:
        print(json.dumps(out))
    elif res.found:
        print(f"wrote {args.out}: {args.method}, {len(res.plan.segments) if res.plan else 0} "
              f"segments, {res.iterations} iterations, tree {res.tree_size}, "
              f"{res.solve_time_s:.3f} s")
        print(_metrics_line(out))
    else:
        print(f"no path found: {res.reason} after {res.iterations} iterations, tree "
              f"{res.tree_size}, {res.solve_time_s:.3f} s; nothing written to {args.out}")
    return EXIT_OK if res.found else EXIT_NOT_FOUND


def _experiment(args: argparse.Namespace) -> int:
    from convnav.experiment import (
        ExperimentConfig,
        experiment_units,
        parse_methods,
        progress_group,
        run_experiment,
    )

    config = ExperimentConfig(trials=args.trials, seed=args.seed,
                              methods=parse_methods(args.methods), extras=not args.no_extras)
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
        handler = {"simulate": _simulate, "plan": _plan, "experiment": _experiment,
                   "figures": _figures_cmd}[args.command]
        return handler(args)
    except ConvnavError as exc:
        print(f"convnav: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        note = (" (an experiment resumes when run again with the same arguments)"
                if getattr(args, "command", None) == "experiment" else "")
        print(f"convnav: interrupted; finished work is kept{note}", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
