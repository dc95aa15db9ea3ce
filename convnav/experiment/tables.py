"""An experiment's summary and tables, pure functions of its rows.

``summarize`` gives Table 1 (per method: success, mean ± sd of log E_a, log E_m, J_accel,
time, path length), Table 2 (share of jointly successful trials in which the row method's
E_a is the smaller), the paired significance tests and the path-weight front; the
``*_md`` functions render them beside the paper's numbers (``convnav.paper``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy import stats

from convnav.experiment.config import DM_METHODS, FORMAT
from convnav.experiment.findings import findings
from convnav.methods import DESCRIPTIONS, PAPER_ROW_OF, paper_row
from convnav.paper import PAPER_TABLE2, TABLE1, TABLE2_ORDER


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
    joint = sorted(set(a) & set(b))
    out: dict[str, Any] = {"n": len(joint), "mean_difference": None, "share_lower": None,
                           "wilcoxon_p": None, "t_p": None}
    if len(joint) < 2:
        return out
    d = np.array([a[t] - b[t] for t in joint])
    out["mean_difference"] = float(d.mean())
    out["share_lower"] = float(np.mean(d < 0))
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
    # the end-point objective (beyond the paper), where it was run
    ("log_Em", "m2e", "m3"), ("log_Em", "m8e", "m10"), ("log_Ea", "m2e", "m2"),
    ("log_Ea", "m8e", "m8"),
    # RRT* in one reading of sec. 2.5 (m4b, m11b), where it was run
    ("log_Ea", "m2", "m4b"), ("log_Ea", "m8", "m4b"), ("log_Ea", "m8", "m11b"),
    ("log_Ea", "m4b", "m3"), ("log_Ea", "m11b", "m10"), ("J_accel", "m4b", "m3"),
    ("J_accel", "m11b", "m10"),
]


def summarize(rows: Sequence[dict[str, Any]], methods: Sequence[str],
              pareto: Sequence[dict[str, Any]] = ()) -> dict[str, Any]:
    """The summary object (summary.json) of these rows for these methods."""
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
            # successes whose executed path keeps D_m < 0 throughout (None: not recorded)
            "path_successes": (sum(1 for r in ok if r.get("path_contracting"))
                               if all("path_contracting" in r for r in ok) else None),
            "failures": {r["trial"]: r["reason"] for r in rs if not r["success"]},
        }

    def col(m: str, key: str) -> dict[int, float]:
        return {r["trial"]: r[key] for r in by.get(m, []) if r["success"]
                and r[key] is not None}

    # the paper's Table 2 methods, each followed by the variants run that take its paper
    # row (m4b after m4, m11b after m11)
    order = [v for m in TABLE2_ORDER
             for v in (m, *(w for w, base in PAPER_ROW_OF.items() if base == m))
             if v in methods]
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
                      "log_Ea": _stats([r["log_Ea"] for r in ok])["mean"],
                      "log_Em": _stats([r["log_Em"] for r in ok])["mean"]})
    summary: dict[str, Any] = {"format": FORMAT, "methods": list(methods), "table1": table1,
                               "table2_order": order,
                               "table2": {a: {b: v[0] for b, v in r.items()}
                                          for a, r in table2.items()},
                               "table2_n": {a: {b: v[1] for b, v in r.items()}
                                            for a, r in table2.items()},
                               "significance": sig, "pareto": front}
    summary["findings"] = findings(summary)
    return summary


def _cell(st: dict[str, Any], digits: int = 3) -> str:
    if st.get("mean") is None:
        return "n/a"
    return f"{st['mean']:+.{digits}f} ± {st['sd']:.{digits}f}"


def _gcell(st: dict[str, Any]) -> str:
    if st.get("mean") is None:
        return "n/a"
    return f"{st['mean']:.3g} ± {st['sd']:.3g}"


def table1_md(s: dict[str, Any]) -> str:
    """table1.md: ours beside the paper's, then the findings."""
    lines = ["# Table 1: success and convergence per method", "",
             "Ours: success in %, then mean ± one standard deviation over successful trials "
             "(time over all trials). Paper: the same columns from its Table 1. J_accel is "
             "defined as in convnav.metrics (the paper's scaling is not given; compare "
             "ratios between methods, not absolute values). For the D_m < 0 methods, "
             "path-wise S % also requires D_m < 0 along the whole executed path "
             "(`path_contracting`); S % is the paper's count (the goal reached, D_m < 0 "
             "checked where the planner checks it).", "",
             "| method | S % | path-wise S % | log E_a | log E_m | J_accel | time s | "
             "path length | paper S % | paper log E_a | paper log E_m | paper J_accel | "
             "paper time s |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for m, r in s["table1"].items():
        p = TABLE1.get(paper_row(m))
        sp = f"{r['success_pct']:.1f}" if r["success_pct"] is not None else "n/a"
        ps = r.get("path_successes")
        path_cell = (f"{100.0 * ps / r['trials']:.1f} ({ps}/{r['trials']})"
                     if m in DM_METHODS and ps is not None and r["trials"] else "-")
        ours = (f"| {m} {r['description']} | {sp} ({r['successes']}/{r['trials']}) | "
                f"{path_cell} | {_cell(r['log_Ea'])} | {_cell(r['log_Em'])} | "
                f"{_gcell(r['J_accel'])} | "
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
    """table2.md: our shares, then the paper's."""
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
        cells = ["-" if paper_row(a) == paper_row(b) else
                 f"{PAPER_TABLE2[paper_row(a)][idx[paper_row(b)]]:.2f}" for b in order]
        lines.append(f"| {a} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def significance_md(s: dict[str, Any]) -> str:
    """significance.md: the paired-difference tests."""
    lines = ["# Paired-difference tests (sec. 3.2)", "",
             "Over the trials in which both methods succeeded: mean of (a - b), the share of "
             "trials with a < b, the Wilcoxon signed-rank p-value and the paired t-test "
             "p-value. p < 0.05 is significant.", "",
             "| metric | a | b | n | mean (a - b) | share a < b | Wilcoxon p | paired t p |",
             "|---|---|---|---|---|---|---|---|"]

    def f(v: Any, fmt: str) -> str:
        return "n/a" if v is None else format(v, fmt)

    for r in s["significance"]:
        lines.append(f"| {r['metric']} | {r['a']} | {r['b']} | {r['n']} | "
                     f"{f(r['mean_difference'], '+.4g')} | {f(r['share_lower'], '.3f')} | "
                     f"{f(r['wilcoxon_p'], '.3g')} | "
                     f"{f(r['t_p'], '.3g')} |")
    return "\n".join(lines) + "\n"


