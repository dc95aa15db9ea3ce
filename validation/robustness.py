"""``python -m validation robustness``: how much imperfection a plan's convergence survives.

One imperfection axis (a field of ``validation.imperfections.Imperfections``) is swept over
given levels; every plan is rolled out in physics at every level (level 0, the ideal robot,
is always included: it is the reference). Plans come as files, or from a ``convnav
experiment`` folder (its methods' successful plans of the first K trials). Each rollout is a
row file in OUT/rows/, written atomically, so a sweep resumes where it stopped; rows run in
this process, a process pool (``--jobs``) or on a Dask cluster (``--executor dask
--scheduler ADDRESS``: every row is an independent task).

Outputs in OUT: ``robustness.csv`` (one row per plan and level), ``table.md`` (per method and
level: median physics log E_a and log E_m, goal success) with each method's *tolerance*
(the level at which its median physics log E_a has risen by 1 from the ideal robot's,
interpolated linearly between levels, with a 95% bootstrap interval over its plans),
``summary.json``, and ``figures/AXIS.png`` (the medians against the level, per method, the
ideal robot's as dashed reference lines).
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from convnav.atomic import atomic_write_text, check_output_folder, file_sha256, save_figure
from convnav.errors import InvalidParameterError, json_number
from convnav.executors import map_units
from validation.imperfections import LEVELS, Imperfections
from validation.swarm import SwarmOptions

AXES = (*LEVELS, "friction")
RISE = 1.0  # the tolerance: where the median log E_a has risen by this from the ideal
MAX_LEVELS = 20


@dataclass(frozen=True)
class RobustUnit:
    """One rollout of the sweep: a plan at one level of the axis."""

    label: str
    method: str
    plan_path: str
    plan_sha256: str
    axis: str
    level: float
    options: SwarmOptions

    @property
    def key(self) -> str:
        """The row's file name in OUT/rows, without .json."""
        return f"{self.label}@{self.level:g}"


def run_unit(u: RobustUnit) -> dict[str, Any]:
    """Roll one plan out at its level; the row."""
    from convnav.planfile import read_plan
    from validation.swarm import rollout

    plan = read_plan(u.plan_path)
    t = time.perf_counter()
    r = rollout(plan, plan.build_hill(), u.options)
    return {"label": u.label, "method": u.method, "axis": u.axis, "level": u.level,
            "phys_log_Ea": json_number(r.log_E_a), "phys_log_Em": json_number(r.log_E_m),
            "goal_reached": bool(r.goal_reached), "valid": r.valid,
            "invalid": "; ".join(r.invalid), "plan_sha256": u.plan_sha256,
            "imperfections": u.options.imperfections.to_json(),
            "wall_s": time.perf_counter() - t}


def plan_sources(plans: list[str], from_dir: str | None, methods: str | None,
                 trials: int | None) -> list[tuple[str, str, Path]]:
    """(label, method, path) of every plan to sweep."""
    out: list[tuple[str, str, Path]] = []
    for p in plans:
        path = Path(p)
        out.append((path.stem, "plan", path))
    if from_dir is not None:
        from convnav.methods import check_method

        d = Path(from_dir)
        names = [m.strip() for m in (methods or "").split(",") if m.strip()]
        if not names:
            raise InvalidParameterError("--methods: name the methods to take from --from")
        for m in names:
            check_method(m)
            found = sorted((d / "plans").glob(f"{m}_[0-9][0-9][0-9][0-9].json"))
            for path in found:
                t = int(path.stem.rsplit("_", 1)[1])
                if (trials is None or t < trials) and path.is_file():
                    out.append((path.stem, m, path))
    if not out:
        raise InvalidParameterError("plans: no plan to sweep (give files or --from DIR)")
    return out


def tolerance(levels: list[float], medians: list[float]) -> float:
    """The level where medians (by level, levels[0] == 0 the ideal) first rise by RISE,
    linearly interpolated; inf when they never do."""
    base = medians[0]
    for i in range(1, len(levels)):
        a, b = medians[i - 1] - base, medians[i] - base
        if b >= RISE:  # +inf (the cloud gone to a point or lost) counts as risen
            if not (math.isfinite(a) and math.isfinite(b)) or b == a:
                return levels[i]
            return levels[i - 1] + (RISE - a) / (b - a) * (levels[i] - levels[i - 1])
    return math.inf


def summarize(rows: list[dict[str, Any]], levels: list[float],
              seed: int = 0) -> dict[str, Any]:
    """Per method: medians by level, goal success, the tolerance and its interval."""
    rng = np.random.default_rng(seed)
    out: dict[str, Any] = {}
    for m in sorted({r["method"] for r in rows}):
        by_plan: dict[str, dict[float, float]] = {}
        em: dict[float, list[float]] = {lv: [] for lv in levels}
        goal: dict[float, list[bool]] = {lv: [] for lv in levels}
        for r in rows:
            if r["method"] == m and r["valid"] and r["phys_log_Ea"] is not None:
                by_plan.setdefault(r["label"], {})[r["level"]] = r["phys_log_Ea"]
                goal[r["level"]].append(bool(r["goal_reached"]))
                if r["phys_log_Em"] is not None:
                    em[r["level"]].append(r["phys_log_Em"])
        plans = [p for p, v in by_plan.items() if all(lv in v for lv in levels)]
        if not plans:
            continue
        table = np.array([[by_plan[p][lv] for lv in levels] for p in plans])
        med = np.median(table, axis=0)
        boot = [tolerance(levels, list(np.median(table[rng.integers(0, len(plans),
                                                                     len(plans))], axis=0)))
                for _ in range(1000)]
        ranked = np.sort(boot)  # order statistics: +inf (never risen) needs no arithmetic
        lo = ranked[int(0.025 * (len(ranked) - 1))]
        hi = ranked[math.ceil(0.975 * (len(ranked) - 1))]
        out[m] = {"plans": len(plans), "median_log_Ea": [float(x) for x in med],
                  "median_log_Em": [float(np.median(em[lv])) if em[lv] else None
                                    for lv in levels],
                  "goal_pct": [100.0 * float(np.mean(goal[lv])) if goal[lv] else None
                               for lv in levels],
                  "tolerance": json_number(tolerance(levels, list(med))),
                  "tolerance_interval": [json_number(float(lo)), json_number(float(hi))]}
    return out


def run_sweep(sources: list[tuple[str, str, Path]], axis: str, levels: list[float],
              base: SwarmOptions, out: Path, *, jobs: int = 1, executor: str = "process",
              scheduler: str | None = None, on_row: Any = None,
              ideal_from: Path | None = None) -> dict[str, Any]:
    """Sweep ``axis`` over ``levels`` for every plan; resumable; returns the summary.
    ``ideal_from``: the folder of an earlier sweep (any axis) with the same options, whose
    ideal-robot rows (level 0) are taken instead of rolled out again."""
    from convnav.planfile import read_json_file

    if axis not in AXES:
        raise InvalidParameterError(f"--axis: unknown {axis!r}; known: {', '.join(AXES)}")
    lv = sorted({0.0, *(float(x) for x in levels)} - ({0.0} if axis == "friction" else set()))
    if axis == "friction":
        lv = [math.nan, *lv]  # the model's own friction is the reference
    if len(lv) > MAX_LEVELS:
        raise InvalidParameterError(f"--levels: at most {MAX_LEVELS}, got {len(lv)}")
    for x in lv:  # every level must make valid Imperfections before anything runs
        _at(base, axis, x)
    check_output_folder(out, "--out")
    rows_dir = out / "rows"
    want = {"format": "convnav-robustness/1", "axis": axis,
            "levels": [json_number(x) for x in lv],
            "base": _config(base)}
    cfg_path = out / "config.json"
    if cfg_path.exists():
        have = read_json_file(cfg_path, "robustness config")
        if have != want:
            raise InvalidParameterError(
                f"--out: {out} holds a sweep of other settings (axis, levels or options); "
                "choose another folder")
    else:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(cfg_path, json.dumps(want, indent=2, sort_keys=True))
    rows_dir.mkdir(exist_ok=True)
    units = [RobustUnit(label, m, str(p), file_sha256(p), axis, x, _at(base, axis, x))
             for label, m, p in sources for x in lv]
    done: dict[str, dict[str, Any]] = {}
    for u in units:
        f = rows_dir / f"{u.key}.json"
        if f.is_file():
            try:
                row = read_json_file(f, "robustness row")
            except Exception:  # a damaged row is redone
                continue
            if isinstance(row, dict) and row.get("plan_sha256") == u.plan_sha256:
                done[u.key] = row
                if on_row is not None:
                    on_row(u, row, False)
    if ideal_from is not None:
        for u, row in _ideal_rows(ideal_from, _config(base), units, done):
            atomic_write_text(rows_dir / f"{u.key}.json", json.dumps(row))
            done[u.key] = row
            if on_row is not None:
                on_row(u, row, False)
    todo = [u for u in units if u.key not in done]
    for u, row in map_units(run_unit, todo, jobs=jobs, executor=executor,
                            scheduler=scheduler, key=lambda u: f"robust-{u.key}"):
        atomic_write_text(rows_dir / f"{u.key}.json", json.dumps(row))
        done[u.key] = row
        if on_row is not None:
            on_row(u, row, True)
    rows = [done[u.key] for u in units]
    ref = [0.0 if math.isnan(x) else x for x in lv]  # friction: nan is the model's own
    for r in rows:
        if r["level"] is None or (isinstance(r["level"], float) and math.isnan(r["level"])):
            r["level"] = 0.0
    summary = {"axis": axis, "levels": [json_number(x) for x in lv],
               "methods": summarize(rows, ref)}
    _write_outputs(out, rows, axis, lv, summary)
    return summary


def _ideal_rows(folder: Path, base: dict[str, Any], units: list[RobustUnit],
                done: dict[str, dict[str, Any]]) -> list[tuple[RobustUnit, dict[str, Any]]]:
    """The ideal-robot rows of ``units`` not yet ``done`` that the sweep in ``folder`` holds
    (same options, same plan file contents), relabelled for this sweep's axis. The ideal
    robot is the same rollout on every axis: every imperfection zero, friction the model's."""
    from convnav.planfile import read_json_file

    cfg = folder / "config.json"
    if not cfg.is_file():
        raise InvalidParameterError(f"--ideal: {folder} holds no robustness sweep")
    have = read_json_file(cfg, "robustness config")
    if not isinstance(have, dict) or have.get("base") != base:
        raise InvalidParameterError(
            f"--ideal: {folder} is a sweep with other options (robots, step, speed, sensing "
            "or seed); its ideal rows do not apply")
    ideal_key = "nan" if have.get("axis") == "friction" else "0"
    out = []
    for u in units:
        if u.key in done or not (u.level == 0.0 or math.isnan(u.level)):
            continue
        f = folder / "rows" / f"{u.label}@{ideal_key}.json"
        if not f.is_file():
            continue
        row = read_json_file(f, "robustness row")
        if isinstance(row, dict) and row.get("plan_sha256") == u.plan_sha256:
            out.append((u, {**row, "axis": u.axis, "level": u.level,
                            "reused_from": str(folder)}))
    return out


def _at(base: SwarmOptions, axis: str, level: float) -> SwarmOptions:
    imp = base.imperfections
    value: Any = None if (axis == "friction" and math.isnan(level)) else level
    return replace(base, imperfections=replace(imp, **{axis: value}))


def _config(o: SwarmOptions) -> dict[str, Any]:
    return {"particles": o.particles, "timestep": o.timestep, "settle_s": o.settle_s,
            "target_speed_mps": o.target_speed_mps, "sensing": o.sensing.value,
            "imperfections": o.imperfections.to_json()}


def _write_outputs(out: Path, rows: list[dict[str, Any]], axis: str, levels: list[float],
                   summary: dict[str, Any]) -> None:
    buf = io.StringIO()
    cols = ["label", "method", "axis", "level", "phys_log_Ea", "phys_log_Em", "goal_reached",
            "valid", "invalid", "wall_s"]
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    atomic_write_text(out / "robustness.csv", buf.getvalue())
    shown = ["model's" if math.isnan(x) else f"{x:g}" for x in levels]
    lines = [f"# Robustness to {axis}", "",
             f"Median physics log E_a / log E_m per method and level ({axis}); goal success "
             "in brackets. Tolerance: the level at which the median has risen by 1 from the "
             "ideal robot's (95% bootstrap interval over plans; inf: never within the levels).",
             "", "| method | plans | " + " | ".join(shown) + " | tolerance |",
             "|---|---|" + "---|" * len(levels) + "---|"]
    for m, s in summary["methods"].items():
        cells = [(f"{v:+.2f}" + ("" if e is None else f" / {e:+.2f}")
                  + ("" if g is None else f" ({g:.0f}%)"))
                 for v, e, g in zip(s["median_log_Ea"], s["median_log_Em"], s["goal_pct"],
                                    strict=True)]
        tol, (lo, hi) = s["tolerance"], s["tolerance_interval"]
        fmt = lambda v: "inf" if v is None else f"{v:.3g}"  # noqa: E731
        lines.append(f"| {m} | {s['plans']} | " + " | ".join(cells)
                     + f" | {fmt(tol)} [{fmt(lo)}, {fmt(hi)}] |")
    atomic_write_text(out / "table.md", "\n".join(lines) + "\n")
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2))
    _figure(out, axis, levels, summary)


def _figure(out: Path, axis: str, levels: list[float], summary: dict[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = [0.0 if math.isnan(v) else v for v in levels]
    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    for i, (m, s) in enumerate(summary["methods"].items()):
        color = f"C{i % 10}"
        for ax, key in zip(axes, ("median_log_Ea", "median_log_Em", "goal_pct"), strict=True):
            ys = [math.nan if v is None else v for v in s[key]]
            ax.plot(x, ys, "o-", color=color, label=f"{m} ({s['plans']} plans)")
            ax.axhline(ys[0], color=color, ls="--", lw=0.7)
    for ax, label in zip(axes, ("median physics log E_a", "median physics log E_m",
                                "goal reached [% of plans]"), strict=True):
        ax.set_xlabel(axis + (" (0: the model's)" if axis == "friction" else ""))
        ax.set_ylabel(label)
    axes[0].set_title(f"robustness to {axis}; dashed: the ideal robot", fontsize=9)
    if summary["methods"]:
        axes[0].legend(fontsize=7)
    fig.tight_layout()
    (out / "figures").mkdir(exist_ok=True)
    save_figure(fig, out / "figures" / f"{axis}.png")
    plt.close(fig)


def add_robustness_parser(sub: Any) -> None:
    """The ``robustness`` subcommand's flags."""
    from convnav.console import finite_number

    p = sub.add_parser("robustness", help="sweep one imperfection over levels, in physics",
                       description=__doc__.split("\n\n")[1].replace("\n", " "))
    p.add_argument("plans", nargs="*", help="convnav-plan/1 files")
    p.add_argument("--from", dest="from_dir", default=None, metavar="DIR",
                   help="a convnav experiment folder to take plans from")
    p.add_argument("--methods", default=None, help="with --from: comma-separated methods")
    p.add_argument("--trials", type=int, default=None, help="with --from: the first K trials")
    p.add_argument("--axis", required=True, choices=AXES, help="the imperfection swept")
    p.add_argument("--levels", required=True,
                   help="comma-separated levels in the axis' unit (0 is always added)")
    p.add_argument("--out", required=True, help="output folder (resumable)")
    p.add_argument("--particles", type=int, default=12,
                   help="robots besides the nominal (12; 3 to 1000)")
    p.add_argument("--timestep", type=finite_number, default=None,
                   help="physics time step [s] (0.00125)")
    p.add_argument("--imperfection-seed", dest="seed", type=int, default=0,
                   help="seed of the robots' draws (0)")
    p.add_argument("--ideal", default=None, metavar="DIR",
                   help="an earlier sweep's folder (any axis, the same options): its ideal "
                        "robot's rows are reused instead of rolled out again")
    p.add_argument("--jobs", type=int, default=1, help="worker processes (1)")
    p.add_argument("--executor", choices=["process", "dask"], default="process",
                   help="process (default) or dask")
    p.add_argument("--scheduler", default=None, help="dask scheduler address")


def robustness_command(args: argparse.Namespace) -> int:
    """``python -m validation robustness``."""
    from convnav.console import EXIT_OK, Progress
    from validation.swarm import at_timestep

    try:
        levels = [float(x) for x in args.levels.split(",") if x.strip()]
    except ValueError:
        raise InvalidParameterError(f"--levels: not numbers: {args.levels!r}") from None
    check_output_folder(args.out, "--out")
    sources = plan_sources(args.plans, args.from_dir, args.methods, args.trials)
    base = SwarmOptions(particles=args.particles,
                        imperfections=Imperfections(seed=args.seed))
    if args.timestep is not None:
        base = at_timestep(base, args.timestep)
    totals: dict[str, int] = {}
    per_plan = len(set(levels) - {0.0}) + 1  # level 0 (friction: the model's) is added
    for _, m, _ in sources:
        totals[m] = totals.get(m, 0) + per_plan
    bar = Progress(totals)
    summary = run_sweep(sources, args.axis, levels, base, Path(args.out), jobs=args.jobs,
                        executor=args.executor, scheduler=args.scheduler,
                        ideal_from=None if args.ideal is None else Path(args.ideal),
                        on_row=lambda u, row, fresh: bar.update(u.method, bool(row["valid"]),
                                                                 fresh))
    bar.close()
    for m, s in summary["methods"].items():
        tol = s["tolerance"]
        print(f"{m:5} {s['plans']:3} plans: median log E_a "
              + " ".join(f"{v:+.2f}" for v in s["median_log_Ea"])
              + f"; tolerance {'beyond the levels' if tol is None else f'{tol:.3g}'}")
    print(f"wrote {args.out}/robustness.csv, table.md, summary.json, figures/{args.axis}.png")
    return EXIT_OK
