"""The handlers of ``python -m validation`` beside compare and rollout: experiment,
calibrate and record, and the helpers every handler shares (``validation.cli`` parses)."""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
from collections.abc import Iterator
from typing import Any

from convnav.console import EXIT_OK


def timestep_of(options: Any, args: argparse.Namespace) -> Any:
    """``options`` at ``--timestep`` when it was given."""
    from validation.swarm import at_timestep

    return options if args.timestep is None else at_timestep(options, args.timestep)


def fmt(v: float) -> str:
    """A log figure for tables: signed, 4 decimals, or inf/nan as they are."""
    return f"{v:+.4f}" if math.isfinite(v) else str(v)


def resolution(options: Any, path: str | None, hill: Any = None,
                radius: float = 0.05) -> Any:
    """The floor for these options, hill and radius; a missing calibration file is one
    warning line."""
    from validation.verdict import resolution_for

    with one_calibration_warning():
        return resolution_for(options, path, hill=hill, radius=radius)


@contextlib.contextmanager
def one_calibration_warning() -> Iterator[None]:
    """CalibrationWarnings raised inside, printed as one line each on stderr, at most one
    per distinct message."""
    import warnings

    from validation.verdict import CalibrationWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", CalibrationWarning)
        try:
            yield
        finally:
            for text in dict.fromkeys(str(w.message) for w in caught
                                      if issubclass(w.category, CalibrationWarning)):
                print(f"python -m validation: warning: {text}", file=sys.stderr)


def experiment_command(args: argparse.Namespace) -> int:
    """``python -m validation experiment DIR``: an experiment folder's plans in physics."""
    from dataclasses import replace
    from pathlib import Path

    from convnav.console import Progress
    from validation.experiment import physics_units, run_physics_experiment
    from validation.swarm import SwarmOptions
    from validation.verdict import Resolution

    methods = None if args.methods.strip() == "all" else [
        m.strip() for m in args.methods.split(",") if m.strip()]
    options = timestep_of(SwarmOptions(particles=args.particles, threads=args.threads), args)
    if args.speed is not None:
        options = replace(options, target_speed_mps=args.speed)
    totals: dict[str, int] = {}
    for u in physics_units(Path(args.dir), methods, args.trials, options,
                           Resolution(None, None, "")):
        totals[u.method] = totals.get(u.method, 0) + 1
    bar = Progress(totals)
    with one_calibration_warning():
        summary = run_physics_experiment(
            args.dir, methods=methods, trials=args.trials, options=options, jobs=args.jobs,
            executor=args.executor, scheduler=args.scheduler, calibration=args.calibration,
            on_unit=lambda u, row, fresh: bar.update(u.method, row["verdict"] != "disagrees",
                                                     fresh))
    bar.close()
    for m, r in summary["methods"].items():
        v = r["verdicts"]
        print(f"{m:4} {r['rollouts']:3} rollouts: agrees {v['agrees']}, below_resolution "
              f"{v['below_resolution']}, disagrees {v['disagrees']}")
    floor = summary["resolution"]["log_E_a"]
    print(f"wrote {args.dir}/physics/physics.csv, table.md, summary.json, figures/ (floor "
          f"{'none' if floor is None else f'{floor:+.2f}'}; "
          f"{summary['wall_s_last_run']:.0f} s)")
    return EXIT_OK


def calibrate_command(args: argparse.Namespace) -> int:
    """``python -m validation calibrate``: measure and store a resolution floor."""
    from validation.calibrate import (
        CalibrationOptions,
        calibrate,
        default_journal,
        store_calibration,
    )
    from validation.swarm import SwarmOptions

    options = timestep_of(SwarmOptions(particles=args.particles, threads=args.threads), args)
    changes = {k: v for k, v in (("threshold", args.threshold), ("max_plans", args.max_plans))
               if v is not None}
    how = CalibrationOptions(pairs=args.pairs, seed=args.seed, **changes)
    from convnav.atomic import check_output_file
    from convnav.plancmd import load_hill
    from validation.verdict import DEFAULT_CALIBRATION

    check_output_file(args.out or DEFAULT_CALIBRATION, "--out")  # before the work
    hill = None if args.hill is None else load_hill(args.hill)
    journal = args.journal or default_journal(options, how, hill)
    if args.journal is None:
        journal.parent.mkdir(parents=True, exist_ok=True)
    print(f"journal {journal} (the same command resumes from it)", flush=True)
    entry = calibrate(options, how, progress=lambda line: print(line, flush=True), hill=hill,
                      journal=journal)
    path = store_calibration(entry, args.out)
    print(f"floor log E_a {entry['log_E_a']:+.3f} written to {path}: {entry['source']}")
    return EXIT_OK


def record_command(args: argparse.Namespace) -> int:
    """``python -m validation record``: a rerun recording of the kinematic simulation."""
    from convnav.planfile import read_plan
    from convnav.simulate import simulate
    from validation.record import check_record_path, record

    plan = read_plan(args.plan)
    hill = plan.build_hill()
    check_record_path(args.out)
    res = simulate(plan, hill, particles=args.particles, rtol=args.rtol,
                   keep_trajectories=True)
    record(args.out, plan, hill, res)
    print(f"recording {args.out} of {args.plan}: log E_a {fmt(res.log_E_a)}, log E_m "
          f"{fmt(res.log_E_m)} (open with: rerun {args.out})")
    return EXIT_OK
