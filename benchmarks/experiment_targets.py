"""The issues' targets read off a finished experiment folder (its trials.csv).

Median solve times and their ratios (m2e / m2, m8e / m8, m4 / m3, m11 / m10, m4b / m3,
m11b / m10), and for the end-point objective the paired log E_m comparison with the RRTs
(share of jointly successful trials with the smaller value, Wilcoxon p), log E_a against
the paper-cost method, the path-length ratio and the successes. Methods missing from the
folder are skipped.

    .venv/bin/python benchmarks/experiment_targets.py benchmarks/experiment_results
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import numpy as np
from scipy import stats

from convnav.experiment.store import read_trials_csv

TIME_RATIOS = (("m2e", "m2"), ("m8e", "m8"), ("m4", "m3"), ("m11", "m10"), ("m4b", "m3"),
               ("m11b", "m10"))
ENDPOINT = (("m2e", "m3", "m2"), ("m8e", "m10", "m8"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path)
    args = ap.parse_args()
    rows = read_trials_csv(args.folder / "trials.csv")
    by: dict[str, dict[int, dict]] = {}
    for r in rows:
        by.setdefault(r["method"], {})[r["trial"]] = r

    def ok(m: str, key: str) -> dict[int, float]:
        return {t: r[key] for t, r in by[m].items() if r["success"]}

    print(f"{args.folder}: {len(rows)} rows")
    for a, b in TIME_RATIOS:
        if a in by and b in by:
            ta = statistics.median(r["time_s"] for r in by[a].values())
            tb = statistics.median(r["time_s"] for r in by[b].values())
            print(f"  median time {a} / {b}: {ta:.3f} s / {tb:.3f} s = {ta / tb:.2f}")
    for e, rrt, paper in ENDPOINT:
        if not {e, rrt, paper} <= set(by):
            continue
        em, er = ok(e, "log_Em"), ok(rrt, "log_Em")
        joint = sorted(set(em) & set(er))
        d = np.array([em[t] - er[t] for t in joint])
        length = np.mean(list(ok(e, "path_length").values())) / np.mean(
            list(ok(paper, "path_length").values()))
        print(f"  {e}: mean log E_m {np.mean(list(em.values())):+.3f} against {rrt}'s "
              f"{np.mean(list(er.values())):+.3f}, lower in {np.mean(d < 0):.1%} of "
              f"{len(joint)} paired trials (Wilcoxon p {stats.wilcoxon(d).pvalue:.2g}); "
              f"mean log E_a {np.mean(list(ok(e, 'log_Ea').values())):+.2f} against "
              f"{paper}'s {np.mean(list(ok(paper, 'log_Ea').values())):+.2f}; path length "
              f"{length:.3f}x {paper}'s; {len(em)}/{len(by[e])} successes, "
              f"{sum(bool(r['goal_reached']) for r in by[e].values())} in the goal square")


if __name__ == "__main__":
    main()
