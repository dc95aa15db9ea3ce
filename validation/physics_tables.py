"""The physics experiment's summary, table, findings and figures (pure functions of its
rows, written into DIR/physics/).

Per method: physics success (the nominal robot ends in the goal square), mean ± sd of
physics log E_a and log E_m beside the kinematic ones, and the shares of each verdict.
Paired comparisons in physics: the share of jointly rolled-out trials in which the first
method's physics E_a is smaller, with the Wilcoxon signed-rank p-value of the paired
difference of log E_a, and the same share kinematically over the same trials. When both
plans of a pair lie below the resolution floor, physics cannot rank them; their number is
reported beside each comparison.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from convnav.atomic import atomic_write_text, save_figure
from validation.verdict import Resolution, Verdict

# (a, b, claim): the paper's convergence claims that physics can re-test, and the
# smoothing conjecture (sec. 4) measured by m3s.
CLAIMS = (
    ("m2", "m3", "T-OPT m2 is more convergent than B-RRT m3"),
    ("m2", "m4", "T-OPT m2 is more convergent than B-RRT* m4"),
    ("m8", "m3", "T-OPT m8 is more convergent than B-RRT m3"),
    ("m8", "m4", "T-OPT m8 is more convergent than B-RRT* m4"),
    ("m8", "m9", "the power controller beats p = 1 (m8 against m9)"),
    ("m3s", "m3", "smoothing B-RRT with T-OPT (m3s) keeps B-RRT's convergence"),
)


def _stats(values: Sequence[float | None]) -> dict[str, Any]:
    a = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if a.size == 0:
        return {"mean": None, "sd": None, "n": 0}
    return {"mean": float(a.mean()), "sd": float(a.std()), "n": int(a.size)}


def _paired(rows: Sequence[dict[str, Any]], a: str, b: str,
            floor: float | None) -> dict[str, Any]:
    from scipy import stats

    by = {(r["method"], r["trial"]): r for r in rows}
    trials = sorted({t for (m, t) in by if m == a} & {t for (m, t) in by if m == b})
    pairs = [(by[(a, t)], by[(b, t)]) for t in trials
             if None not in (by[(a, t)]["phys_log_Ea"], by[(b, t)]["phys_log_Ea"],
                             by[(a, t)]["kin_log_Ea"], by[(b, t)]["kin_log_Ea"])]
    out: dict[str, Any] = {"a": a, "b": b, "n": len(pairs), "physics_share": None,
                           "kinematic_share": None, "wilcoxon_p": None,
                           "both_below_floor": 0}
    if not pairs:
        return out
    phys = np.array([x["phys_log_Ea"] - y["phys_log_Ea"] for x, y in pairs])
    kin = np.array([x["kin_log_Ea"] - y["kin_log_Ea"] for x, y in pairs])
    out["physics_share"] = float(np.mean(phys < 0))
    out["kinematic_share"] = float(np.mean(kin < 0))
    if floor is not None:
        out["both_below_floor"] = sum(1 for x, y in pairs
                                      if x["kin_log_Ea"] < floor and y["kin_log_Ea"] < floor)
    if len(pairs) >= 2 and np.any(phys != 0):
        out["wilcoxon_p"] = float(stats.wilcoxon(phys).pvalue)
    return out


def _finding(claim: str, p: dict[str, Any]) -> dict[str, Any]:
    ps, ks = p["physics_share"], p["kinematic_share"]
    if ps is None or ks is None:
        status = "not measured"
    else:
        if ps > 0.5 and ks > 0.5:
            status = "holds in physics"
        elif ks > 0.5:
            status = "holds only kinematically"
        elif ps > 0.5:
            status = "holds only in physics"
        else:
            status = "holds in neither"
        wp = p["wilcoxon_p"]
        status += (" (significant, p < 0.05)" if wp is not None and wp < 0.05
                   else " (not significant at this n)")
    evidence = ("no paired trials" if ps is None else
                f"physics share {ps:.2f}, kinematic {ks:.2f}, n = {p['n']}, Wilcoxon p = "
                + ("n/a" if p["wilcoxon_p"] is None else f"{p['wilcoxon_p']:.3g}")
                + f", both below the floor in {p['both_below_floor']}")
    return {"claim": claim, "status": status, "evidence": evidence}


def summarize_physics(rows: Sequence[dict[str, Any]], resolution: Resolution) -> dict[str, Any]:
    """The summary object (DIR/physics/summary.json)."""
    methods = list(dict.fromkeys(r["method"] for r in rows))
    per: dict[str, Any] = {}
    for m in methods:
        rs = [r for r in rows if r["method"] == m]
        per[m] = {
            "rollouts": len(rs),
            "physics_successes": sum(1 for r in rs if r["phys_goal_reached"]),
            **{k: _stats([r[k] for r in rs]) for k in ("kin_log_Ea", "phys_log_Ea",
                                                      "kin_log_Em", "phys_log_Em")},
            "verdicts": {v.value: sum(1 for r in rs if r["verdict"] == v.value)
                         for v in Verdict},
            "invalid": sum(1 for r in rs if r["invalid"]),
        }
    floor = resolution.log_E_a
    paired = [_paired(rows, a, b, floor) for a, b, _ in CLAIMS]
    findings = [_finding(claim, p) for (_, _, claim), p in zip(CLAIMS, paired, strict=True)]
    findings.append({"claim": "T-OPT plans are smoother than the RRT ones",
                     "status": "not measured in physics",
                     "evidence": "J_accel is a property of the plan, the same in both "
                                 "(see the kinematic experiment's table1.md)"})
    return {"methods": per, "paired": paired, "findings": findings,
            "resolution": resolution.to_json()}


def _cell(st: dict[str, Any]) -> str:
    return "n/a" if st["mean"] is None else f"{st['mean']:+.2f} ± {st['sd']:.2f}"


def physics_table_md(s: dict[str, Any]) -> str:
    """table.md: per method, the paired comparisons and the findings."""
    floor = s["resolution"]["log_E_a"]
    lines = ["# The experiment in physics", "",
             f"Resolution floor: log E_a {'none' if floor is None else f'{floor:+.2f}'} "
             f"({s['resolution']['source']}).", "",
             "| method | rollouts | physics S % | kin log E_a | phys log E_a | kin log E_m | "
             "phys log E_m | agrees | below_resolution | disagrees | invalid |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for m, r in s["methods"].items():
        n = r["rollouts"]
        v = r["verdicts"]
        share = {k: f"{100 * v[k] / n:.0f}%" for k in v}
        lines.append(f"| {m} | {n} | {100 * r['physics_successes'] / n:.0f} | "
                     f"{_cell(r['kin_log_Ea'])} | {_cell(r['phys_log_Ea'])} | "
                     f"{_cell(r['kin_log_Em'])} | {_cell(r['phys_log_Em'])} | "
                     f"{share['agrees']} | {share['below_resolution']} | "
                     f"{share['disagrees']} | {r['invalid']} |")
    lines += ["", "| a | b | n | share a < b in physics | kinematically | Wilcoxon p | "
              "both below floor |", "|---|---|---|---|---|---|---|"]
    for p in s["paired"]:
        def f(v: Any, fmt: str) -> str:
            return "n/a" if v is None else format(v, fmt)

        lines.append(f"| {p['a']} | {p['b']} | {p['n']} | {f(p['physics_share'], '.2f')} | "
                     f"{f(p['kinematic_share'], '.2f')} | {f(p['wilcoxon_p'], '.3g')} | "
                     f"{p['both_below_floor']} |")
    lines += ["", "## Findings", ""]
    lines += [f"- {f['claim']}: **{f['status']}** ({f['evidence']})" for f in s["findings"]]
    return "\n".join(lines) + "\n"


def draw_physics_figures(out: Path, rows: Sequence[dict[str, Any]],
                         floor: float | None) -> list[Path]:
    """Kinematic against physics log E_a and log E_m, one colour per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    written = []
    for key, label, with_floor in (("Ea", "log E_a", True), ("Em", "log E_m", False)):
        fig, ax = plt.subplots(figsize=(5.5, 5))
        pts = [(r[f"kin_log_{key}"], r[f"phys_log_{key}"]) for r in rows
               if r[f"kin_log_{key}"] is not None and r[f"phys_log_{key}"] is not None]
        for m in dict.fromkeys(r["method"] for r in rows):
            sub = [(r[f"kin_log_{key}"], r[f"phys_log_{key}"]) for r in rows
                   if r["method"] == m and r[f"phys_log_{key}"] is not None
                   and r[f"kin_log_{key}"] is not None]
            if sub:
                xs, ys = zip(*sub, strict=True)
                ax.scatter(xs, ys, s=14, label=m)
        if pts:
            lo = min(min(p) for p in pts) - 0.3
            hi = max(max(p) for p in pts) + 0.3
            ax.plot([lo, hi], [lo, hi], color="0.4", lw=0.8, label="identity")
            if with_floor and floor is not None:
                ax.axhline(floor, color="tab:red", lw=0.8, ls="--", label="resolution floor")
                ax.axvline(floor, color="tab:red", lw=0.5, ls=":")
        ax.set_xlabel(f"kinematic {label}")
        ax.set_ylabel(f"physics {label}")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
        fig.tight_layout()
        path = out / f"kinematic_vs_physics_{key}.png"
        save_figure(fig, path, dpi=120)
        plt.close(fig)
        written.append(path)
    return written


def write_physics_tables(dir_: Path, rows: Sequence[dict[str, Any]], resolution: Resolution,
                         wall_s: float) -> dict[str, Any]:
    """summary.json, table.md and figures/ from the rows; returns the summary."""
    s = summarize_physics(rows, resolution)
    s["wall_s_last_run"] = wall_s
    s["rollout_wall_s"] = float(sum(r["wall_s"] for r in rows))
    atomic_write_text(dir_ / "table.md", physics_table_md(s))
    atomic_write_text(dir_ / "summary.json", json.dumps(s, indent=2) + "\n")
    draw_physics_figures(dir_ / "figures", rows, resolution.log_E_a)
    return s
