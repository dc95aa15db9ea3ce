"""The ``convnav`` command line: thin argument parsing over the library.

    convnav simulate PLAN.json [--particles N] [--rtol R] [--json]
    convnav plan --method shortest --start X Y --goal X Y --out PLAN.json [--n N] [--dt DT]

Exit status: 0 on success, 2 on bad input (one line on stderr, no traceback).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

from convnav.errors import ConvnavError

EXIT_OK = 0
EXIT_NOT_FOUND = 1
EXIT_BAD_INPUT = 2


class UsageError(ConvnavError):
    """Bad command-line usage."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line, raised rather than printed."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{self.prog}: {message}")


def _finite(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return v


def _json_number(v: float) -> float | None:
    return v if math.isfinite(v) else None


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="convnav", description=__doc__.split("\n\n")[0] if __doc__ else None)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sim = sub.add_parser("simulate", help="kinematic particle simulation of a plan")
    sim.add_argument("plan", help="a convnav-plan/1 file")
    sim.add_argument("--particles", type=int, default=40, help="particles on the circle (40)")
    sim.add_argument("--rtol", type=_finite, default=1e-8, help="integrator rtol (1e-8)")
    sim.add_argument("--json", action="store_true", help="print one JSON object")

    plan = sub.add_parser("plan", help="plan a trajectory and write it as convnav-plan/1")
    plan.add_argument("--method", required=True, choices=["shortest"],
                      help="shortest: straight line to the goal centre, p = 1")
    plan.add_argument("--start", nargs=2, type=_finite, required=True, metavar=("X", "Y"))
    plan.add_argument("--goal", nargs=2, type=_finite, required=True, metavar=("X", "Y"))
    plan.add_argument("--out", required=True, help="where to write the plan")
    plan.add_argument("--n", type=int, default=None, help="waypoints N")
    plan.add_argument("--dt", type=_finite, default=None, help="time step dt [s]")
    plan.add_argument("--json", action="store_true", help="print one JSON object")
    return parser


def _simulate(args: argparse.Namespace) -> int:
    from convnav.metrics import acceleration_cost
    from convnav.plan import read_plan
    from convnav.simulate import simulate

    plan = read_plan(args.plan)
    hill = plan.build_hill()
    res = simulate(plan, hill, particles=args.particles, rtol=args.rtol)
    j_accel = acceleration_cost(plan, res.boundaries, hill)
    if args.json:
        out: dict[str, Any] = {
            "E_a": _json_number(res.E_a),
            "E_m": _json_number(res.E_m),
            "log_E_a": _json_number(res.log_E_a),
            "log_E_m": _json_number(res.log_E_m),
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


def _plan(args: argparse.Namespace) -> int:
    from convnav.discretization import Discretization
    from convnav.hill import PaperHill
    from convnav.plan import write_plan
    from convnav.planners.shortest import straight_line_plan

    kwargs: dict[str, Any] = {}
    if args.n is not None:
        kwargs["n"] = args.n
    if args.dt is not None:
        kwargs["dt"] = args.dt
    hill = PaperHill()
    plan = straight_line_plan(hill, args.start, args.goal, Discretization(**kwargs))
    write_plan(plan, args.out)
    if args.json:
        print(json.dumps({"status": "written", "out": args.out, "segments": len(plan.segments)}))
    else:
        print(f"wrote {args.out}: {plan.method}, {len(plan.segments)} segments")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        handler = {"simulate": _simulate, "plan": _plan}[args.command]
        return handler(args)
    except ConvnavError as exc:
        print(f"convnav: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
