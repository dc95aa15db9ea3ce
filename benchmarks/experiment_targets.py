"""The issues' targets read off a finished experiment folder (its trials.csv).

Median solve times and their ratios (m2e / m2, m8e / m8, m4 / m3, m11 / m10, m4b / m3,
m11b / m10), and for the end-point objective the paired log E_m comparison with the RRTs
(share of jointly successful trials with the smaller value, Wilcoxon p), log E_a against
the paper-cost method, the path-length ratio and the successes. Methods missing from a
folder are skipped. Several folders are read one after the other, for example the seed-0
trials beside the held-out ones (seed 1) on which m2e's weight was never tuned:

    .venv/bin/python benchmarks/experiment_targets.py benchmarks/experiment_results \
        benchmarks/experiment_results_seed1
"""

from __future__ import annotations

import argparse
import json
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
    ap.add_argument("folders", type=Path, nargs="+")
    for folder in ap.parse_args().folders:
        report(folder)


def report(folder: Path) -> None:
    """Print the targets of one experiment folder."""
    rows = read_trials_csv(folder / "trials.csv")
    seed = json.loads((folder / "config.json").read_text(encoding="utf-8")).get("seed")
    by: dict[str, dict[int, dict]] = {}
    for r in rows:
        by.setdefault(r["method"], {})[r["trial"]] = r

    def ok(m: str, key: str) -> dict[int, float]:
        return {t: r[key] for t, r in by[m].items() if r["success"]}

    print(f"{folder} (seed {seed}): {len(rows)} rows")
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
