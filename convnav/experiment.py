"""The paper's experiment (sec. 3): methods m1-m11 over seeded random trials.

For each (method, trial): plan with :func:`convnav.methods.plan_method`, simulate the plan
(40 particles, r = eta = 0.05), and record success (a plan was found and its nominal ends in
the goal square), log E_a, log E_m, J_accel, planning time, path length and goal reached.
Every method gets the same start/goal pairs (``random_pairs(hill, trials, seed)``), so
comparisons are paired. RRT seeds derive from (seed, trial, method).

Layout of the output folder DIR:

| path | what |
|---|---|
| config.json | what was run: trials, seed, methods, particles, radius, the presets' parameters |
| rows/<method>/<trial>.json | one finished trial, written atomically as it ends |
| plans/<method>_<trial>.json | its plan (convnav-plan/1), written before the row |
| pareto/<rho>/<trial>.json | the path-weight sweep for the price-of-convergence figure |
| trials.csv, table1.md, table2.md, significance.md, summary.json | derived from rows/ only |

Resuming: a run started again with the same arguments skips every unit whose row exists,
and all derived files are rebuilt from rows/, so they come out the same as an uninterrupted
run's (planning times are measured, so they are the only figures that differ). A DIR made
with other arguments is refused. A planner that raises records a failure row with the
reason; the run goes on.

Determinism: T-OPT and the RRT planners are deterministic given their seed, except that the
RRT presets also carry wall-time budgets (30 s, 10 s for RRT*); a trial that runs into one
depends on the machine's speed.
"""

from __future__ import annotations

import csv
import io
import json
import math
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field, is_dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from convnav.atomic import atomic_write_text
from convnav.errors import ConvnavError, InvalidParameterError, check_integer, json_number
from convnav.hill import PaperHill
from convnav.methods import DESCRIPTIONS, METHODS, check_method
from convnav.paper import TABLE1

FORMAT = "convnav-experiment/1"
CSV_COLUMNS = ["method", "trial", "start_x", "start_y", "goal_x", "goal_y", "success",
               "log_Ea", "log_Em", "J_accel", "time_s", "path_length", "goal_reached",
               "reason"]
TABLE2_ORDER = ("m8", "m2", "m4", "m9", "m11", "m10", "m3")  # the paper's Table 2 rows
PAPER_TABLE2 = {
    "m8": (0, 0.66, 0.67, 0.9, 0.73, 0.67, 0.72),
    "m2": (0.34, 0, 0.6, 0.72, 0.63, 0.6, 0.63),
    "m4": (0.33, 0.4, 0, 0.5, 0.66, 0.64, 0.64),
    "m9": (0.099, 0.28, 0.5, 0, 0.59, 0.57, 0.57),
    "m11": (0.27, 0.37, 0.34, 0.41, 0, 0.51, 0.53),
    "m10": (0.33, 0.4, 0.36, 0.43, 0.49, 0, 0.57),
    "m3": (0.28, 0.37, 0.36, 0.42, 0.47, 0.43, 0),
}
PARETO_RHO = (1e2, 3e2, 1e3, 3e3, 1e4, 3e4, 1e5)
PARETO_TRIALS = 20
FIGURE_RRT_SEEDS = 5  # B-RRT runs on trial 0 for Fig. 2 (seeds 1..5)
TOPT_METHODS = ("m1", "m2", "m5", "m8", "m9")
RRT_METHODS = ("m3", "m4", "m6", "m7", "m10", "m11")


class ExperimentError(ConvnavError):
    """An experiment cannot be run as asked (e.g. DIR holds a different experiment)."""


def _jsonable(x: Any) -> Any:
    if is_dataclass(x) and not isinstance(x, type):
        return {k: _jsonable(v) for k, v in asdict(x).items()}
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if hasattr(x, "value"):
        return x.value
    return x


def preset_parameters(method: str) -> dict[str, Any]:
    from convnav.planners.presets import RRT_PRESETS
    from convnav.topt.presets import TOPT_PRESETS

    opts = TOPT_PRESETS.get(method) or RRT_PRESETS.get(method)
    return dict(_jsonable(opts)) if opts is not None else {}


@dataclass(frozen=True)
class ExperimentConfig:
    trials: int = 200
    seed: int = 0
    methods: tuple[str, ...] = METHODS
    particles: int = 40
    radius: float = 0.05
    extras: bool = True  # the Pareto sweep and Fig. 2's extra B-RRT runs

    def __post_init__(self) -> None:
        check_integer("trials", self.trials, low=1)
        check_integer("seed", self.seed, low=0)
        check_integer("particles", self.particles, low=3)
        if not self.methods:
            raise InvalidParameterError("methods: at least one method is needed")
        for m in self.methods:
            check_method(m)
        if len(set(self.methods)) != len(self.methods):
            raise InvalidParameterError(f"methods: repeated in {','.join(self.methods)}")

    def to_json(self) -> dict[str, Any]:
        return {"format": FORMAT, "trials": self.trials, "seed": self.seed,
                "methods": list(self.methods), "particles": self.particles,
                "radius": self.radius, "extras": self.extras,
                "hill": PaperHill().spec(),
                "pareto_rho": list(PARETO_RHO) if self.extras else [],
                "pareto_trials": PARETO_TRIALS, "figure_rrt_seeds": FIGURE_RRT_SEEDS,
                "parameters": {m: preset_parameters(m) for m in self.methods}}


def parse_methods(text: str) -> tuple[str, ...]:
    if text.strip() == "all":
        return METHODS
    names = tuple(t.strip() for t in text.split(",") if t.strip())
    for n in names:
        check_method(n)
    return names


def unit_seed(seed: int, trial: int, method: str) -> int:
    index = (*METHODS, "straight").index(method)
    return int(np.random.SeedSequence([seed, trial, index]).generate_state(1)[0])


# One Topt per process, so that each worker compiles the NLPs once.
_TOPT: dict[str, Any] = {}


def _topt() -> Any:
    if "topt" not in _TOPT:
        from convnav.topt import Topt

        _TOPT["topt"] = Topt(PaperHill())
    return _TOPT["topt"]


@dataclass(frozen=True)
class Unit:
    """One piece of work: a (method, trial) cell, or a Pareto (rho, trial) solve."""

    kind: str  # "trial" or "pareto"
    method: str
    trial: int
    start: tuple[float, float]
    goal: tuple[float, float]
    seed: int
    particles: int
    radius: float
    rho: float | None = None

    @property
    def key(self) -> str:
        if self.kind == "figure":
            return f"figure/{self.method}_{self.trial:04d}_seed{self.seed}"
        if self.kind == "pareto":
            return f"pareto/{self.rho:g}/{self.trial:04d}"
        return f"rows/{self.method}/{self.trial:04d}"


def run_unit(unit: Unit) -> dict[str, Any]:
    """Plan and simulate one unit. Never raises for a planner failure: the row says why.
    Returns {"row": ..., "plan": plan JSON text or None}."""
    from convnav.metrics import acceleration_cost
    from convnav.planfile import plan_to_json
    from convnav.simulate import simulate

    hill = PaperHill()
    row: dict[str, Any] = {"method": unit.method, "trial": unit.trial,
                           "start_x": unit.start[0], "start_y": unit.start[1],
                           "goal_x": unit.goal[0], "goal_y": unit.goal[1], "success": False,
                           "log_Ea": None, "log_Em": None, "J_accel": None, "time_s": None,
                           "path_length": None, "goal_reached": False, "reason": ""}
    if unit.kind == "pareto":
        row["rho"] = unit.rho
    plan_text = None
    try:
        if unit.kind == "pareto":
            from convnav.topt.presets import TOPT_PRESETS

            opts = TOPT_PRESETS["m2"]
            opts = replace(opts, weights=replace(opts.weights, rho=float(unit.rho or 0.0)))
            t0 = time.perf_counter()
            res = _topt().solve(unit.start, unit.goal, opts, method=f"m2 rho={unit.rho:g}")
            plan = res.plan if res.feasible else None
            status, seconds = res.status.value, res.solve_time_s or time.perf_counter() - t0
        else:
            from convnav.methods import plan_method

            out = plan_method(unit.method, hill, unit.start, unit.goal, seed=unit.seed,
                              topt=_topt() if unit.method in TOPT_METHODS else None)
            plan, status, seconds = out.plan, out.status, out.time_s
        row["time_s"] = seconds
        if plan is None:
            row["reason"] = f"no plan: {status}"
        else:
            plan_text = plan_to_json(plan)
            sim = simulate(plan, hill, particles=unit.particles, radius=unit.radius)
            row.update(log_Ea=json_number(sim.log_E_a), log_Em=json_number(sim.log_E_m),
                       J_accel=json_number(acceleration_cost(plan, sim.boundaries, hill)),
                       path_length=sim.path_length, goal_reached=bool(sim.goal_reached),
                       success=bool(sim.goal_reached))
            row["reason"] = "" if sim.goal_reached else "plan does not end in the goal square"
    except Exception as exc:  # a planner crash is a failed trial, not a failed run
        last = traceback.extract_tb(exc.__traceback__)[-1]
        row["reason"] = (f"error: {type(exc).__name__}: {exc} "
                         f"({Path(last.filename).name}:{last.lineno})")
        row["success"] = False
    return {"row": row, "plan": plan_text}


class Experiment:
    """An experiment in a folder: its units, what is done, and the derived files."""

    def __init__(self, config: ExperimentConfig, out: str | Path):
        self.config, self.dir = config, Path(out)

    # -- setup -------------------------------------------------------------------------------
    def prepare(self) -> None:
        """Create DIR, or check that it holds this very experiment."""
        want = self.config.to_json()
        cfg = self.dir / "config.json"
        if cfg.exists():
            try:
                have = json.loads(cfg.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise ExperimentError(f"out: {cfg} is unreadable ({exc})") from None
            if have != want:
                diff = [k for k in want if have.get(k) != want[k]] or ["format"]
                raise ExperimentError(
                    f"out: {self.dir} holds an experiment with different "
                    f"{', '.join(diff)}; use a new folder (nothing was changed)")
        elif self.dir.exists() and any(self.dir.iterdir()):
            raise ExperimentError(f"out: {self.dir} exists, is not empty and holds no "
                                  "config.json; use a new folder")
        else:
            atomic_write_text(cfg, json.dumps(want, indent=2, sort_keys=True) + "\n")

    def pairs(self) -> np.ndarray:
        from convnav.trials import random_pairs

        return random_pairs(PaperHill(), self.config.trials, self.config.seed)

    def units(self) -> list[Unit]:
        c = self.config
        pairs = self.pairs()
        out = []
        for m in c.methods:
            for t in range(c.trials):
                s, g = pairs[t]
                out.append(Unit("trial", m, t, (float(s[0]), float(s[1])),
                                (float(g[0]), float(g[1])), unit_seed(c.seed, t, m),
                                c.particles, c.radius))
        if c.extras and "m3" in c.methods:
            s, g = pairs[0]
            for k in range(1, FIGURE_RRT_SEEDS + 1):
                out.append(Unit("figure", "m3", 0, (float(s[0]), float(s[1])),
                                (float(g[0]), float(g[1])), k, c.particles, c.radius))
        if c.extras:
            for rho in PARETO_RHO:
                for t in range(min(PARETO_TRIALS, c.trials)):
                    s, g = pairs[t]
                    out.append(Unit("pareto", "m2", t, (float(s[0]), float(s[1])),
                                    (float(g[0]), float(g[1])), 0, c.particles, c.radius,
                                    rho))
        return out

    def done(self, unit: Unit) -> bool:
        return (self.dir / f"{unit.key}.json").exists()

    def store(self, unit: Unit, result: dict[str, Any]) -> None:
        if result["plan"] is not None and unit.kind == "trial":
            atomic_write_text(self.dir / "plans" / f"{unit.method}_{unit.trial:04d}.json",
                          result["plan"])
        if result["plan"] is not None and unit.kind == "figure":
            atomic_write_text(self.dir / f"{unit.key}.plan.json", result["plan"])
        atomic_write_text(self.dir / f"{unit.key}.json",
                      json.dumps(result["row"], sort_keys=True) + "\n")

    # -- results -------------------------------------------------------------------------------
    def rows(self) -> list[dict[str, Any]]:
        out = []
        for m in self.config.methods:
            for t in range(self.config.trials):
                p = self.dir / "rows" / m / f"{t:04d}.json"
                if p.exists():
                    out.append(json.loads(p.read_text(encoding="utf-8")))
        return out

    def pareto_rows(self) -> list[dict[str, Any]]:
        out = []
        for rho in PARETO_RHO if self.config.extras else ():
            for t in range(min(PARETO_TRIALS, self.config.trials)):
                p = self.dir / "pareto" / f"{rho:g}" / f"{t:04d}.json"
                if p.exists():
                    out.append(json.loads(p.read_text(encoding="utf-8")))
        return out

    def write_tables(self, wall_s: float | None = None) -> dict[str, Any]:
        rows = self.rows()
        atomic_write_text(self.dir / "trials.csv", trials_csv(rows))
        summary = summarize(rows, self.config.methods, self.pareto_rows())
        if wall_s is not None:
            prev = self.dir / "summary.json"
            summary["wall_s_last_run"] = wall_s
            if prev.exists():
                old = json.loads(prev.read_text(encoding="utf-8"))
                summary["wall_s_total"] = old.get("wall_s_total", 0.0) + wall_s
            else:
                summary["wall_s_total"] = wall_s
        atomic_write_text(self.dir / "table1.md", table1_md(summary))
        atomic_write_text(self.dir / "table2.md", table2_md(summary))
        atomic_write_text(self.dir / "significance.md", significance_md(summary))
        atomic_write_text(self.dir / "summary.json", json.dumps(summary, indent=2) + "\n")
        return summary


# -- derived files (pure functions of the rows) ------------------------------------------------

def _csv_value(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def trials_csv(rows: Sequence[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for r in rows:
        w.writerow([_csv_value(r.get(c)) for c in CSV_COLUMNS])
    return buf.getvalue()


def read_trials_csv(path: str | Path) -> list[dict[str, Any]]:
    """trials.csv back into rows (numbers as floats, flags as bools, blanks as None)."""
    out = []
    with open(path, encoding="utf-8", newline="") as f:
        for rec in csv.DictReader(f):
            row: dict[str, Any] = {}
            for k, v in rec.items():
                if k in ("method", "reason"):
                    row[k] = v
                elif k == "trial":
                    row[k] = int(v)
                elif k in ("success", "goal_reached"):
                    row[k] = v == "1"
                else:
                    row[k] = float(v) if v != "" else None
            out.append(row)
    return out


def _stats(values: Sequence[float]) -> dict[str, float | None]:
    a = np.asarray([v for v in values if v is not None], dtype=float)
    if a.size == 0:
        return {"mean": None, "sd": None, "n": 0}
    return {"mean": float(a.mean()), "sd": float(a.std()), "n": int(a.size)}


def _share(a: dict[int, float], b: dict[int, float]) -> tuple[float | None, int]:
    joint = sorted(set(a) & set(b))
    if not joint:
        return None, 0
    return float(np.mean([a[t] < b[t] for t in joint])), len(joint)


def _paired(a: dict[int, float], b: dict[int, float]) -> dict[str, Any]:
    from scipy import stats

    joint = sorted(set(a) & set(b))
    out: dict[str, Any] = {"n": len(joint), "mean_difference": None, "wilcoxon_p": None,
                           "t_p": None}
    if len(joint) < 2:
        return out
    d = np.array([a[t] - b[t] for t in joint])
    out["mean_difference"] = float(d.mean())
    if np.all(d == 0):
        out["wilcoxon_p"] = out["t_p"] = 1.0
        return out
    out["wilcoxon_p"] = float(stats.wilcoxon(d).pvalue)
    out["t_p"] = float(stats.ttest_1samp(d, 0.0).pvalue)
    return out


COMPARISONS = [
    ("log_Ea", "m2", "m3"), ("log_Ea", "m2", "m4"), ("log_Ea", "m8", "m3"),
    ("log_Ea", "m8", "m4"), ("log_Ea", "m8", "m9"), ("log_Ea", "m8", "m10"),
    ("log_Ea", "m8", "m11"), ("log_Ea", "m2", "m8"), ("log_Ea", "m1", "m2"),
    ("log_Em", "m2", "m3"), ("log_Em", "m8", "m10"),
    ("J_accel", "m2", "m3"), ("J_accel", "m2", "m4"), ("J_accel", "m8", "m10"),
    ("J_accel", "m8", "m11"), ("J_accel", "m4", "m3"),
]


def summarize(rows: Sequence[dict[str, Any]], methods: Sequence[str],
              pareto: Sequence[dict[str, Any]] = ()) -> dict[str, Any]:
    by: dict[str, list[dict[str, Any]]] = {m: [] for m in methods}
    for r in rows:
        by.setdefault(r["method"], []).append(r)
    table1 = {}
    for m in methods:
        rs = by.get(m, [])
        ok = [r for r in rs if r["success"]]
        table1[m] = {
            "description": DESCRIPTIONS[m], "trials": len(rs), "successes": len(ok),
            "success_pct": 100.0 * len(ok) / len(rs) if rs else None,
            "log_Ea": _stats([r["log_Ea"] for r in ok]),
            "log_Em": _stats([r["log_Em"] for r in ok]),
            "J_accel": _stats([r["J_accel"] for r in ok]),
            "time_s": _stats([r["time_s"] for r in rs if r["time_s"] is not None]),
            "path_length": _stats([r["path_length"] for r in ok]),
            "E_m_below_1": sum(1 for r in ok if r["log_Em"] is not None and r["log_Em"] < 0),
            "failures": {r["trial"]: r["reason"] for r in rs if not r["success"]},
        }

    def col(m: str, key: str) -> dict[int, float]:
        return {r["trial"]: r[key] for r in by.get(m, []) if r["success"]
                and r[key] is not None}

    order = [m for m in TABLE2_ORDER if m in methods]
    table2 = {a: {b: _share(col(a, "log_Ea"), col(b, "log_Ea")) for b in order}
              for a in order}
    sig = [{"metric": k, "a": a, "b": b, **_paired(col(a, k), col(b, k))}
           for k, a, b in COMPARISONS if a in methods and b in methods]
    front = []
    for rho in sorted({r["rho"] for r in pareto}):
        rs = [r for r in pareto if r["rho"] == rho]
        ok = [r for r in rs if r["success"]]
        front.append({"rho": rho, "trials": len(rs), "successes": len(ok),
                      "path_length": _stats([r["path_length"] for r in ok])["mean"],
                      "log_Ea": _stats([r["log_Ea"] for r in ok])["mean"]})
    summary: dict[str, Any] = {"format": FORMAT, "methods": list(methods), "table1": table1,
                               "table2_order": order,
                               "table2": {a: {b: v[0] for b, v in r.items()}
                                          for a, r in table2.items()},
                               "table2_n": {a: {b: v[1] for b, v in r.items()}
                                            for a, r in table2.items()},
                               "significance": sig, "pareto": front}
    summary["findings"] = findings(summary)
    return summary


def _share_text(v: float | None) -> str:
    return "share = n/a" if v is None else f"share = {v:.3f}"


def findings(s: dict[str, Any]) -> list[dict[str, Any]]:
    """The paper's four qualitative findings, each with whether our tables reproduce it."""
    t1, t2 = s["table1"], s["table2"]
    out = []

    def add(text: str, holds: bool | None, evidence: str) -> None:
        out.append({"finding": text, "reproduced": holds, "evidence": evidence})

    m1 = t1.get("m1", {}).get("log_Ea", {}).get("mean")
    add("the shortest path is not convergent on average (m1 mean log E_a > 0)",
        None if m1 is None else m1 > 0,
        "m1 mean log E_a = n/a" if m1 is None else f"m1 mean log E_a = {m1:+.3f}")
    for a in ("m2", "m8"):
        for b in ("m3", "m4"):
            v = t2.get(a, {}).get(b)
            add(f"T-OPT {a} has the smaller E_a than {b} in most paired trials",
                None if v is None else v > 0.5, _share_text(v))
    v = t2.get("m8", {}).get("m9")
    add("the power controller beats p = 1 (m8 smaller E_a than m9 in most trials)",
        None if v is None else v > 0.5, _share_text(v))
    # Like for like: each T-OPT method against the RRT methods of its constraint class.
    classes = (("unconstrained", "m2", ("m3", "m4")), ("D_a < 0", "m8", ("m10", "m11")),
               ("D_m < 0", "m5", ("m6", "m7")))
    held, parts = [], []
    for label, a, bs in classes:
        ja = t1.get(a, {}).get("J_accel", {}).get("mean")
        for b in bs:
            jb = t1.get(b, {}).get("J_accel", {}).get("mean")
            if ja is None or jb is None:
                continue
            held.append(ja < jb)
            parts.append(f"{label}: {a} {ja:.3g} {'<' if ja < jb else '>='} {b} {jb:.3g}")
    add("T-OPT plans are smoother (lower mean J_accel) than the RRT ones of the same "
        "constraint class", all(held) if held else None, "; ".join(parts))
    return out


def _cell(st: dict[str, Any], digits: int = 3) -> str:
    if st.get("mean") is None:
        return "n/a"
    return f"{st['mean']:+.{digits}f} ± {st['sd']:.{digits}f}"


def _gcell(st: dict[str, Any]) -> str:
    if st.get("mean") is None:
        return "n/a"
    return f"{st['mean']:.3g} ± {st['sd']:.3g}"


def table1_md(s: dict[str, Any]) -> str:
    lines = ["# Table 1: success and convergence per method", "",
             "Ours: success in %, then mean ± one standard deviation over successful trials "
             "(time over all trials). Paper: the same columns from its Table 1. J_accel is "
             "defined as in convnav.metrics (the paper's scaling is not given; compare "
             "ratios between methods, not absolute values).", "",
             "| method | S % | log E_a | log E_m | J_accel | time s | path length | "
             "paper S % | paper log E_a | paper log E_m | paper J_accel | paper time s |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for m, r in s["table1"].items():
        p = TABLE1.get(m)
        sp = f"{r['success_pct']:.1f}" if r["success_pct"] is not None else "n/a"
        ours = (f"| {m} {r['description']} | {sp} ({r['successes']}/{r['trials']}) | "
                f"{_cell(r['log_Ea'])} | {_cell(r['log_Em'])} | {_gcell(r['J_accel'])} | "
                f"{_gcell(r['time_s'])} | {_gcell(r['path_length'])} |")
        if p is None:
            lines.append(ours + " - | - | - | - | - |")
        else:
            lines.append(ours + f" {p.success:g} | {p.log_ea[0]:+.3g} ± {p.log_ea[1]:.3g} | "
                         f"{p.log_em[0]:+.3g} ± {p.log_em[1]:.3g} | "
                         f"{p.j_accel[0]:.3g} ± {p.j_accel[1]:.3g} | "
                         f"{p.time_s[0]:.3g} ± {p.time_s[1]:.3g} |")
    lines += ["", "## Findings", ""]
    for f in s["findings"]:
        mark = {True: "reproduced", False: "NOT reproduced", None: "not measured"}
        lines.append(f"- {f['finding']}: **{mark[f['reproduced']]}** ({f['evidence']})")
    return "\n".join(lines) + "\n"


def table2_md(s: dict[str, Any]) -> str:
    order = s["table2_order"]
    lines = ["# Table 2: share of jointly successful trials in which the row method's E_a "
             "is smaller than the column method's", "",
             "| ours | " + " | ".join(order) + " |", "|---" * (len(order) + 1) + "|"]
    for a in order:
        cells = ["-" if a == b or s["table2"][a][b] is None else
                 f"{s['table2'][a][b]:.2f} (n={s['table2_n'][a][b]})" for b in order]
        lines.append(f"| {a} | " + " | ".join(cells) + " |")
    lines += ["", "| paper | " + " | ".join(order) + " |", "|---" * (len(order) + 1) + "|"]
    idx = {m: i for i, m in enumerate(TABLE2_ORDER)}
    for a in order:
        cells = ["-" if a == b else f"{PAPER_TABLE2[a][idx[b]]:.2f}" for b in order]
        lines.append(f"| {a} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def significance_md(s: dict[str, Any]) -> str:
    lines = ["# Paired-difference tests (sec. 3.2)", "",
             "Over the trials in which both methods succeeded: mean of (a - b), the Wilcoxon "
             "signed-rank p-value and the paired t-test p-value. p < 0.05 is significant.", "",
             "| metric | a | b | n | mean (a - b) | Wilcoxon p | paired t p |",
             "|---|---|---|---|---|---|---|"]

    def f(v: Any, fmt: str) -> str:
        return "n/a" if v is None else format(v, fmt)

    for r in s["significance"]:
        lines.append(f"| {r['metric']} | {r['a']} | {r['b']} | {r['n']} | "
                     f"{f(r['mean_difference'], '+.4g')} | {f(r['wilcoxon_p'], '.3g')} | "
                     f"{f(r['t_p'], '.3g')} |")
    return "\n".join(lines) + "\n"


# -- running ---------------------------------------------------------------------------------

@dataclass
class Progress:
    """A live per-method progress line on stderr: done/total, successes, ETA."""

    totals: dict[str, int]
    done: dict[str, int] = field(default_factory=dict)
    ok: dict[str, int] = field(default_factory=dict)
    start: float = field(default_factory=time.perf_counter)
    new: int = 0
    stream: Any = None
    last: float = 0.0

    def update(self, method: str, success: bool, fresh: bool = True) -> None:
        self.done[method] = self.done.get(method, 0) + 1
        self.ok[method] = self.ok.get(method, 0) + int(success)
        self.new += int(fresh)
        now = time.perf_counter()
        tty = getattr(self.stream or sys.stderr, "isatty", lambda: False)()
        every = 1.0 if tty else 10.0  # a log file gets a line every 10 s, a terminal a live line
        if now - self.last > every or sum(self.done.values()) == sum(self.totals.values()):
            self.last = now
            self.show()

    def line(self) -> str:
        left = sum(self.totals.values()) - sum(self.done.values())
        el = time.perf_counter() - self.start
        eta = el / self.new * left if self.new else math.nan
        parts = [f"{m} {self.done.get(m, 0)}/{n} ok {self.ok.get(m, 0)}"
                 for m, n in self.totals.items()]
        eta_s = f"{eta:.0f}s" if math.isfinite(eta) else "?"
        return f"[{el:.0f}s, ETA {eta_s}] " + " | ".join(parts)

    def show(self) -> None:
        s = self.stream or sys.stderr
        if getattr(s, "isatty", lambda: False)():
            s.write("\r" + self.line()[:250] + "\x1b[K")
        else:
            s.write(self.line() + "\n")
        s.flush()


def _pool_map(units: list[Unit], jobs: int) -> Iterable[tuple[Unit, dict[str, Any]]]:
    if jobs == 1:
        for u in units:
            yield u, run_unit(u)
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ctx = mp.get_context("spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
        futures = {pool.submit(run_unit, u): u for u in units}
        for fut in as_completed(futures):
            yield futures[fut], fut.result()


def _dask_map(units: list[Unit], scheduler: str) -> Iterable[tuple[Unit, dict[str, Any]]]:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise InvalidParameterError(
            "executor: dask is not installed (pip install 'convnav[cluster]')") from None
    try:
        client = Client(scheduler, timeout=30)
    except (OSError, TimeoutError, ValueError) as exc:
        raise InvalidParameterError(f"scheduler: cannot connect to {scheduler}: {exc}") from None
    try:
        futures = {client.submit(run_unit, u, pure=False, key=f"convnav-{u.key}"): u
                   for u in units}
        for fut in as_completed(list(futures)):
            yield futures[fut], fut.result()
    finally:
        client.close()


def run_experiment(config: ExperimentConfig, out: str | Path, *, jobs: int = 1,
                   executor: str = "process", scheduler: str | None = None,
                   progress: bool = True,
                   on_unit: Callable[[Unit], None] | None = None) -> dict[str, Any]:
    """Run (or resume) the experiment into ``out``; returns the summary."""
    check_integer("jobs", jobs, low=1)
    if executor not in ("process", "dask"):
        raise InvalidParameterError(f"executor: must be 'process' or 'dask', got {executor!r}")
    if executor == "dask" and not scheduler:
        raise InvalidParameterError("scheduler: --executor dask needs --scheduler ADDRESS")
    exp = Experiment(config, out)
    exp.prepare()
    units = exp.units()
    todo = [u for u in units if not exp.done(u)]
    totals: dict[str, int] = {}
    for u in units:
        name = u.method if u.kind == "trial" else u.kind
        totals[name] = totals.get(name, 0) + 1
    bar = Progress(totals) if progress else None
    if bar is not None:
        for u in units:
            if exp.done(u):
                row = json.loads((exp.dir / f"{u.key}.json").read_text(encoding="utf-8"))
                bar.update(u.method if u.kind == "trial" else u.kind, row["success"],
                           fresh=False)
    t0 = time.perf_counter()
    stream = _dask_map(todo, scheduler or "") if executor == "dask" else _pool_map(todo, jobs)
    for unit, result in stream:
        exp.store(unit, result)
        if on_unit is not None:
            on_unit(unit)
        if bar is not None:
            bar.update(unit.method if unit.kind == "trial" else unit.kind,
                       bool(result["row"]["success"]))
    if bar is not None and getattr(sys.stderr, "isatty", lambda: False)():
        sys.stderr.write("\n")
    return exp.write_tables(time.perf_counter() - t0)
