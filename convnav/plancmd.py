"""The ``convnav plan`` subcommand: flags -> planner options, one planner run, its output.

Every flag belongs to a planner family: the grid (``--n``, ``--dt``) to the straight line
and T-OPT; ``--mode``, ``--backend``, ``--transcription``, ``--init`` to T-OPT; the RRT group
to the RRT family; the power bounds to T-OPT and the RRTs. A flag given to a method it
does not apply to is refused with one line naming it (exit 2), never silently ignored.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path
from typing import Any

from convnav.atomic import check_output_file
from convnav.console import EXIT_NOT_FOUND, EXIT_OK, UsageError, finite_number
from convnav.errors import json_number

GRID_FLAGS = ("n", "dt")
TOPT_FLAGS = ("mode", "backend", "transcription", "init", "objective")
RRT_FLAGS = ("constraint", "bias", "action_size", "rewire_radius", "candidates", "seed",
             "max_iter", "time_limit", "star_extension", "rewire")
POWER_FLAGS = ("p_min", "p_max", "p_fixed", "contraction")
MAX_CANDIDATES = 1024
MAX_ITERATIONS = 10_000_000
MAX_TIME_LIMIT_S = 86_400.0
MAX_SEED = 2**63 - 1


def add_plan_parser(sub: Any) -> None:
    """The ``plan`` subparser and its flags."""
    from convnav.planners.presets import RRT_DESCRIPTIONS, RRT_PLANNERS
    from convnav.topt.presets import TOPT_DESCRIPTIONS

    described = {**TOPT_DESCRIPTIONS, **RRT_DESCRIPTIONS}
    order = sorted(described, key=lambda k: (int(k[1:].rstrip("bew")), k))
    presets = "; ".join(f"{k}: {described[k]}" for k in order)
    plan = sub.add_parser(
        "plan", help="plan a trajectory and write it as convnav-plan/1",
        description="Plan on the paper hill (or --hill SPEC.json). Methods: shortest (straight "
                    "line to the goal centre, p = 1), topt (trajectory optimization), kd-rrt, "
                    "b-rrt, cr-rrt, b-rrt-star, cr-rrt-star (the RRT family), and the paper's "
                    f"presets {presets}; m3s: B-RRT smoothed by T-OPT (m3's plan as m2's "
                    "initial guess). m5, m6, m7 require D_m < 0 along the whole path and stop "
                    "with a curvature certificate when it is impossible.")
    plan.add_argument("--method", required=True,
                      choices=["shortest", "topt", *RRT_PLANNERS, *order, "m3s"],
                      help="planner or method preset (convnav methods lists them)")
    plan.add_argument("--start", nargs=2, type=finite_number, required=True, metavar=("X", "Y"),
                      help="start point in plan units, inside the hill's map (the paper "
                           "hill's is [-2, 2] x [0, 2.5]; a DEM's is in metres from its "
                           "south-west node)")
    plan.add_argument("--goal", nargs=2, type=finite_number, required=True, metavar=("X", "Y"),
                      help="goal centre in plan units, inside the map")
    plan.add_argument("--goal-half-width", type=finite_number, default=None, metavar="ETA",
                      help="half width of the goal square, plan units (default 2%% of the "
                           "map's smaller side: 0.05 on the paper hill)")
    plan.add_argument("--out", required=True,
                      help="where to write the plan (a new or regular file; written atomically)")
    plan.add_argument("--hill", default=None, metavar="SPEC.json",
                      help="the hill: a JSON file holding a plan file's hill object "
                           '(default {"kind": "paper"})')
    plan.add_argument("--n", type=int, default=None,
                      help="T-OPT waypoints N (50, split into shorter segments on a coarse "
                           "raster's long pairs; 2 to 2000)")
    plan.add_argument("--dt", type=finite_number, default=None,
                      help="T-OPT time step dt [s] between waypoints (50; in (0, 1e6])")
    plan.add_argument("--p-min", type=finite_number, default=None,
                      help="lower bound on the power p (0; in [-10, p-max])")
    plan.add_argument("--p-max", type=finite_number, default=None,
                      help="upper bound on the power p (2; in [p-min, 10])")
    plan.add_argument("--p-fixed", type=finite_number, default=None,
                      help="fix the power p (e.g. 1, the constant-speed controller (5))")
    plan.add_argument("--contraction", choices=["path", "waypoints"], default=None,
                      help="with D_m < 0: along the whole path (default) or at the waypoints / "
                           "tree nodes only (the paper's check)")
    topt = plan.add_argument_group("T-OPT")
    topt.add_argument("--mode", choices=["none", "dm", "da"], default=None,
                      help="constraint: none, D_m < 0 (22) or D_a < 0 (23)")
    topt.add_argument("--backend", choices=["ipopt", "scp", "slsqp"], default=None,
                      help="ipopt (default), scp or slsqp")
    topt.add_argument("--transcription", choices=["exact", "euler"], default=None,
                      help="exact (default) or euler")
    topt.add_argument("--init", default=None,
                      help="initial guess: a plan file on the same hill (default: the straight "
                           "line)")
    topt.add_argument("--objective", choices=["paper", "endpoint"], default=None,
                      help="paper: cost (19) (default); endpoint: its divergence terms "
                           "replaced by log sigma_max and log det of the plan's transition "
                           "matrix")
    rrt = plan.add_argument_group("RRT family")
    rrt.add_argument("--constraint", choices=["dm", "da"], default=None,
                     help="CR-RRT constraint: D_m < 0 (22) or D_a < 0 (23)")
    rrt.add_argument("--bias", type=finite_number, default=None, help="B-RRT bias b (1.5; >= 0)")
    rrt.add_argument("--action-size", type=finite_number, default=None,
                     help="action size a in map units, plan units on the paper hill "
                          "(convnav.scale) (0.025 RRT, 0.005 RRT*)")
    rrt.add_argument("--rewire-radius", type=finite_number, default=None,
                     help="RRT* rewire radius r in map units (0.025)")
    rrt.add_argument("--candidates", type=int, default=None,
                     help=f"actions per extension (16; at most {MAX_CANDIDATES})")
    rrt.add_argument("--seed", type=int, default=None, help="random seed, an integer >= 0 (0)")
    rrt.add_argument("--max-iter", type=int, default=None,
                     help=f"iteration budget (200000 RRT, 60000 RRT*; at most {MAX_ITERATIONS})")
    rrt.add_argument("--time-limit", type=finite_number, default=None,
                     help=f"time budget [s] (30 RRT, 10 RRT*; at most {MAX_TIME_LIMIT_S:g})")
    rrt.add_argument("--star-extension", choices=["nearest", "biased"], default=None,
                     help="RRT*: extend to the candidate nearest the sample (default) or with "
                          "B-RRT's biased selection (the paper's reading)")
    rrt.add_argument("--no-rewire", dest="rewire", action="store_const", const=False,
                     default=None, help="RRT*: choose parents but skip the neighbour rewiring")
    plan.add_argument("--json", action="store_true", help="print one JSON object")


def _family(method: str) -> str:
    from convnav.planners.presets import RRT_PLANNERS, RRT_PRESETS

    if method == "shortest":
        return "shortest"
    if method == "m3s":
        return "m3s"
    if method in RRT_PLANNERS or method in RRT_PRESETS:
        return "rrt"
    return "topt"


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def check_flags(args: argparse.Namespace) -> None:
    """Refuse flags that do not apply to the method, and out-of-range budgets."""
    family = _family(args.method)
    allowed = {"shortest": GRID_FLAGS, "topt": GRID_FLAGS + TOPT_FLAGS + POWER_FLAGS,
               "rrt": RRT_FLAGS + POWER_FLAGS, "m3s": ("seed",)}[family]
    for name in GRID_FLAGS + TOPT_FLAGS + RRT_FLAGS + POWER_FLAGS:
        if getattr(args, name) is not None and name not in allowed:
            raise UsageError(f"{_flag(name)} does not apply to --method {args.method}")
    if args.p_fixed is not None and (args.p_min is not None or args.p_max is not None):
        raise UsageError("--p-fixed cannot be combined with --p-min/--p-max")
    for name, low, high in (("candidates", 1, MAX_CANDIDATES), ("max_iter", 1, MAX_ITERATIONS),
                            ("seed", 0, MAX_SEED), ("time_limit", 0.0, MAX_TIME_LIMIT_S)):
        v = getattr(args, name)
        if v is not None and not low <= v <= high:
            raise UsageError(f"{_flag(name)} must be in [{low}, {high:g}], got {v}")


def _grid(args: argparse.Namespace) -> Any:
    from convnav.discretization import Discretization

    kwargs = {k: getattr(args, k) for k in GRID_FLAGS if getattr(args, k) is not None}
    return Discretization(**kwargs)


def _powers(args: argparse.Namespace) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if args.contraction is not None:
        out["contraction"] = args.contraction
    if args.p_fixed is not None:
        return {**out, "p_fixed": args.p_fixed}
    if args.p_min is not None or args.p_max is not None:
        out["p_fixed"] = None
    out.update({k: getattr(args, k) for k in ("p_min", "p_max") if getattr(args, k) is not None})
    return out


def topt_options(args: argparse.Namespace) -> Any:
    """T-OPT options from the method (``topt`` or a preset) and the flags."""
    from convnav.topt.presets import topt_preset
    from convnav.topt.problem import Objective, ToptOptions

    base = ToptOptions() if args.method == "topt" else topt_preset(args.method)
    changes: dict[str, Any] = {"grid": _grid(args), **_powers(args)}
    if any(getattr(args, name) is not None for name in GRID_FLAGS):
        changes["segment_cells"] = 0.0  # the grid asked for, not split (convnav.topt.coarse)
    for name in ("mode", "transcription"):
        if getattr(args, name) is not None:
            changes[name] = getattr(args, name)
    if args.objective is not None:
        if base.objective is Objective.SHORTEST:
            raise UsageError(f"--objective does not apply to --method {args.method} (the "
                             "shortest path)")
        changes["objective"] = {"paper": Objective.CONVERGENT,
                                "endpoint": Objective.ENDPOINT}[args.objective]
    options = replace(base, **changes)
    _check_contraction(args, options.mode.value)
    return options


def _check_contraction(args: argparse.Namespace, constraint: str) -> None:
    if args.contraction is not None and constraint != "dm":
        raise UsageError(f"--contraction applies to D_m < 0 only; --method {args.method} "
                         f"has constraint {constraint}")


def rrt_options(args: argparse.Namespace) -> Any:
    """RRT options from the method (a planner name or a preset) and the flags."""
    from convnav.planners.presets import RRT_PLANNERS, rrt_preset

    base = RRT_PLANNERS[args.method] if args.method in RRT_PLANNERS else rrt_preset(args.method)
    changes: dict[str, Any] = _powers(args)
    for name in RRT_FLAGS:
        if name != "seed" and getattr(args, name) is not None:
            changes[name] = getattr(args, name)
    options = replace(base, **changes)
    _check_contraction(args, options.constraint.value)
    for name in ("star_extension", "rewire"):
        if getattr(args, name) is not None and not options.star:
            raise UsageError(f"{_flag(name) if name != 'rewire' else '--no-rewire'} applies "
                             f"to RRT* only, not to --method {args.method}")
    return options


def _hill(args: argparse.Namespace) -> Any:
    from convnav.hill import PaperHill

    return PaperHill() if args.hill is None else load_hill(args.hill)


def load_hill(path: str) -> Any:
    """The hill a ``--hill SPEC.json`` file describes (a relative file in it is taken
    relative to SPEC's folder); UsageError naming the flag otherwise."""
    from convnav.errors import HillError
    from convnav.hill import hill_from_spec
    from convnav.planfile import read_json_file

    spec = read_json_file(path, "--hill")
    if not isinstance(spec, dict):
        raise UsageError(f"--hill {path}: must hold a hill object, e.g. "
                         '{"kind": "dem", ...}')
    try:
        return hill_from_spec(spec, str(Path(path).resolve().parent))
    except HillError as exc:
        raise UsageError(f"--hill {path}: {exc}") from None


def _metrics(plan: Any, hill: Any) -> dict[str, Any]:
    """The kinematic figures printed after planning (40 particles)."""
    from convnav.simulate import simulate

    res = simulate(plan, hill)
    return {"E_a": json_number(res.E_a), "E_m": json_number(res.E_m),
            "goal_reached": res.goal_reached, "path_length": res.path_length}


def _metrics_line(figs: dict[str, Any]) -> str:
    return (f"E_a {figs['E_a']:.4g}, E_m {figs['E_m']:.4g}, path length "
            f"{figs['path_length']:.4g}, goal reached {figs['goal_reached']}")


def _finish(args: argparse.Namespace, hill: Any, plan: Any, out: dict[str, Any],
            done: str, missing: str) -> int:
    """Write the plan (when there is one, with its figures in ``out``), print ``out`` as
    JSON or the ``done`` line and the figures (or the ``missing`` line); the exit status."""
    from convnav.planfile import write_plan

    out = {"path_length": None, "E_a": None, "E_m": None, "goal_reached": False, **out}
    if plan is not None:
        out.update(_metrics(plan, hill))
        write_plan(plan, args.out)
    if args.json:
        print(json.dumps(out))
    elif plan is not None:
        print(done)
        print(_metrics_line(out))
    else:
        print(f"{missing}; nothing written to {args.out}")
    return EXIT_OK if plan is not None else EXIT_NOT_FOUND


def run_plan(args: argparse.Namespace) -> int:
    """Plan, write the plan (only when one was found), print the figures."""
    from convnav.planfile import write_plan

    check_flags(args)
    check_output_file(args.out)
    hill = _hill(args)
    family = _family(args.method)
    if family == "shortest":
        from convnav.planners.shortest import straight_line_plan

        plan = straight_line_plan(hill, args.start, args.goal, _grid(args),
                                  goal_half_width=args.goal_half_width)
        figs = _metrics(plan, hill)
        write_plan(plan, args.out)
        if args.json:
            print(json.dumps({"status": "written", "objective": None, "solve_time_s": 0.0,
                              **figs}))
        else:
            print(f"wrote {args.out}: {plan.method}, {len(plan.segments)} segments; "
                  + _metrics_line(figs))
        return EXIT_OK
    if family == "rrt":
        return _plan_rrt(args, hill)
    if family == "m3s":
        return _plan_smoothed(args, hill)
    return _plan_topt(args, hill)


def _plan_smoothed(args: argparse.Namespace, hill: Any) -> int:
    from convnav.methods import plan_method

    res = plan_method("m3s", hill, args.start, args.goal, seed=args.seed or 0,
                      goal_half_width=args.goal_half_width)
    return _finish(args, hill, res.plan, {"status": res.status, "solve_time_s": res.time_s,
                                          **res.stats},
                   f"wrote {args.out}: m3s (B-RRT then T-OPT m2), status {res.status}, "
                   f"{res.time_s:.3f} s", f"no feasible plan: {res.status}")


def _plan_topt(args: argparse.Namespace, hill: Any) -> int:
    from convnav.methods import solve_topt
    from convnav.planfile import read_plan
    from convnav.topt import Topt

    options = topt_options(args)
    init = read_plan(args.init) if args.init is not None else None
    if init is not None and init.hill != hill.spec():
        raise UsageError(f"--init {args.init}: its plan is on another hill "
                         f"({init.hill.get('kind')}) than --hill's; plan on the same hill")
    backend = args.backend or "ipopt"
    result, fallback = solve_topt(Topt(hill), args.start, args.goal, options, seed=0,
                                  goal_half_width=args.goal_half_width,
                                  method=args.method, backend=backend, init=init)
    out = {"status": result.status.value, "objective": result.objective,
           "solve_time_s": result.solve_time_s + fallback.get("rrt_time_s", 0.0),
           "feasible": result.feasible, "iterations": result.iterations,
           "max_violation": result.max_violation, "terms": result.terms,
           "solver_status": result.solver_status, **fallback,
           "certificate": (result.certificate.to_json() if result.certificate is not None
                           else None)}
    return _finish(
        args, hill, result.plan if result.feasible else None, out,
        f"wrote {args.out}: {args.method} ({options.mode.value}, {backend}), status "
        f"{result.status.value}, objective {result.objective:.6g}, {result.iterations} "
        f"iterations, {result.solve_time_s:.3f} s",
        f"no feasible plan: {result.certificate.status_text}, {out['solve_time_s']:.3f} s"
        if result.certificate is not None else
        f"no feasible plan: status {result.status.value} ({result.solver_status}), max "
        f"violation {result.max_violation:.3g}, {result.iterations} iterations, "
        f"{out['solve_time_s']:.3f} s")


def _plan_rrt(args: argparse.Namespace, hill: Any) -> int:
    from convnav.planners.search import plan_rrt

    options = rrt_options(args)
    res = plan_rrt(hill, args.start, args.goal, options, seed=args.seed or 0,
                   goal_half_width=args.goal_half_width,
                   method=args.method)
    out = {"found": res.found, "solve_time_s": res.solve_time_s,
           "iterations": res.iterations, "tree_size": res.tree_size, "reason": res.reason,
           "certificate": (res.certificate.to_json() if res.certificate is not None
                           else None)}
    segments = len(res.plan.segments) if res.plan is not None else 0
    return _finish(
        args, hill, res.plan, out,
        f"wrote {args.out}: {args.method}, {segments} segments, {res.iterations} "
        f"iterations, tree {res.tree_size}, {res.solve_time_s:.3f} s",
        f"no path found: {res.reason} after {res.iterations} iterations, tree "
        f"{res.tree_size}, {res.solve_time_s:.3f} s")
