"""convnav.experiment: a small experiment end to end, its tables recomputed from trials.csv,
resume after an interruption, refusal of a mismatched rerun, failure rows, and the Dask
executor against the process pool."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import convnav.experiment.run
import convnav.methods
from convnav.cli import main
from convnav.experiment import (
    CSV_COLUMNS,
    ExperimentConfig,
    ExperimentError,
    read_trials_csv,
    run_experiment,
)

SMALL = ExperimentConfig(trials=2, seed=3, methods=("m1", "m9", "m3"), extras=False)


def _rows_without_time(path: Path) -> list[dict[str, Any]]:
    rows = read_trials_csv(path)
    for r in rows:
        r.pop("time_s")
    return rows


def _summary_without_time(path: Path) -> dict[str, Any]:
    s = json.loads(path.read_text())
    for k in ("wall_s_last_run", "wall_s_total"):
        s.pop(k, None)
    for r in s["table1"].values():
        r.pop("time_s")
    return s


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("exp") / "ref"
    run_experiment(SMALL, out, jobs=1)
    return out


def test_a_small_experiment_runs_end_to_end(reference: Path) -> None:
    with open(reference / "trials.csv", newline="") as f:
        reader = csv.reader(f)
        assert next(reader) == CSV_COLUMNS
        body = list(reader)
    assert len(body) == 6
    for name in ("table1.md", "table2.md", "significance.md", "summary.json", "config.json"):
        assert (reference / name).stat().st_size > 0
    for r in read_trials_csv(reference / "trials.csv"):
        plan = reference / "plans" / f"{r['method']}_{r['trial']:04d}.json"
        assert plan.exists() == (r["log_Ea"] is not None)


def test_tables_agree_with_trials_csv(reference: Path) -> None:
    rows = read_trials_csv(reference / "trials.csv")
    table1 = (reference / "table1.md").read_text()
    for m in SMALL.methods:
        mine = [r for r in rows if r["method"] == m]
        ok = [r for r in mine if r["success"]]
        pct = 100.0 * len(ok) / len(mine)
        line = next(x for x in table1.splitlines() if x.startswith(f"| {m} "))
        cells = [c.strip() for c in line.split("|")[1:-1]]
        assert cells[1].startswith(f"{pct:.1f} ({len(ok)}/{len(mine)})")
        if m in ("m5", "m6", "m7"):
            along = [r for r in ok if r["path_contracting"]]
            assert cells[2] == f"{100.0 * len(along) / len(mine):.1f} ({len(along)}/{len(mine)})"
        else:
            assert cells[2] == "-"
        if ok:
            ea = np.array([r["log_Ea"] for r in ok])
            assert cells[3] == f"{ea.mean():+.3f} ± {ea.std():.3f}"
    # Table 2, recomputed: share of jointly successful trials with the smaller E_a.
    summary = json.loads((reference / "summary.json").read_text())
    ea = {(r["method"], r["trial"]): r["log_Ea"] for r in rows if r["success"]}
    for a in ("m9", "m3"):
        for b in ("m9", "m3"):
            joint = [t for t in range(SMALL.trials) if (a, t) in ea and (b, t) in ea]
            want = np.mean([ea[a, t] < ea[b, t] for t in joint]) if joint else None
            assert summary["table2"][a][b] == pytest.approx(want)


def test_an_interrupted_run_resumes_to_the_same_files(tmp_path: Path, reference: Path) -> None:
    out = tmp_path / "resumed"
    seen: list[str] = []

    def stop_after_two(unit: Any, row: dict[str, Any], fresh: bool) -> None:
        seen.append(unit.key)
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_experiment(SMALL, out, jobs=1, on_unit=stop_after_two)
    assert len(list((out / "rows").rglob("*.json"))) == 2
    assert not (out / "trials.csv").exists()
    redone: list[str] = []
    run_experiment(SMALL, out, jobs=1, on_unit=lambda u, row, fresh: fresh and redone.append(u.key))
    assert len(redone) == 4 and not set(redone) & set(seen)  # only what was missing
    assert _rows_without_time(out / "trials.csv") == _rows_without_time(
        reference / "trials.csv")
    for name in ("table2.md", "significance.md"):
        assert (out / name).read_text() == (reference / name).read_text()
    assert _summary_without_time(out / "summary.json") == _summary_without_time(
        reference / "summary.json")


def test_a_mismatched_rerun_is_refused(tmp_path: Path, reference: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    before = (reference / "trials.csv").read_text()
    for other in (ExperimentConfig(trials=2, seed=4, methods=SMALL.methods, extras=False),
                  ExperimentConfig(trials=2, seed=3, methods=("m1",), extras=False)):
        with pytest.raises(ExperimentError, match="different"):
            run_experiment(other, reference)
    assert (reference / "trials.csv").read_text() == before
    rc = main(["experiment", "--trials", "2", "--seed", "5", "--methods", "m1",
               "--out", str(reference), "--no-figures", "--no-extras"])
    err = capsys.readouterr().err
    assert rc == 2 and "different" in err and len(err.strip().splitlines()) == 1
    assert main(["experiment", "--trials", "2", "--methods", "m99", "--out",
                 str(tmp_path / "x")]) == 2


def test_a_planner_failure_is_a_row_with_its_reason(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    real = convnav.methods.plan_method

    def flaky(name: str, hill: Any, start: Any, goal: Any, **kw: Any) -> Any:
        if name == "m9":
            raise RuntimeError("solver exploded")
        return real(name, hill, start, goal, **kw)

    monkeypatch.setattr(convnav.experiment.run, "plan_method", flaky)
    cfg = ExperimentConfig(trials=2, seed=3, methods=("m1", "m9"), extras=False)
    run_experiment(cfg, tmp_path / "e")
    rows = read_trials_csv(tmp_path / "e" / "trials.csv")
    bad = [r for r in rows if r["method"] == "m9"]
    assert len(bad) == 2 and not any(r["success"] for r in bad)
    assert all("RuntimeError: solver exploded" in r["reason"] for r in bad)
    assert all(r["success"] for r in rows if r["method"] == "m1")


def test_a_plan_whose_simulated_robot_stops_is_a_failed_row_not_an_error(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The experiment's own simulation of a plan is the judge: a robot that stops there on
    flat ground fails the trial with the simulator's reason (and the plan is kept)."""
    from convnav.errors import SimulationError

    def stops(*_a: Any, **_k: Any) -> Any:
        raise SimulationError("segment 44: the nominal robot reaches flat ground")

    monkeypatch.setattr(convnav.experiment.run, "simulate", stops)
    cfg = ExperimentConfig(trials=1, seed=3, methods=("m1",), extras=False)
    run_experiment(cfg, tmp_path / "e")
    (row,) = read_trials_csv(tmp_path / "e" / "trials.csv")
    assert not row["success"] and row["reason"].startswith("the executed plan stops: segment 44")
    assert (tmp_path / "e" / "plans" / "m1_0000.json").is_file()


def test_the_dask_executor_gives_the_process_pool_rows(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    cfg = ExperimentConfig(trials=2, seed=3, methods=("m1", "m3"), extras=False)
    run_experiment(cfg, tmp_path / "pool", jobs=2)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=":0") as cluster:
        run_experiment(cfg, tmp_path / "dask", executor="dask",
                       scheduler=cluster.scheduler_address)
    assert _rows_without_time(tmp_path / "dask" / "trials.csv") == _rows_without_time(
        tmp_path / "pool" / "trials.csv")


def test_a_killed_run_resumes_to_the_same_rows(tmp_path: Path, reference: Path) -> None:
    """kill -9 in the middle of a run: the rows written survive, nothing half-written is
    taken for a result, and the rerun completes to the uninterrupted run's rows."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "convnav", "experiment", "--trials", "2", "--seed", "3",
           "--methods", "m1,m9,m3", "--jobs", "1", "--no-extras", "--no-figures",
           "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if len(list((out / "rows").rglob("*.json"))) >= 3:
            break
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done = len(list((out / "rows").rglob("*.json")))
    assert 3 <= done < 6, done
    assert subprocess.run(cmd, capture_output=True, timeout=300).returncode == 0
    assert _rows_without_time(out / "trials.csv") == _rows_without_time(
        reference / "trials.csv")


def test_the_progress_line_shows_counts_successes_and_an_eta() -> None:
    import io

    from convnav.console import Progress

    out = io.StringIO()
    bar = Progress({"m1": 2, "m3": 1}, stream=out)
    bar.update("m1", True)
    bar.update("m1", False)
    bar.update("m3", True)  # the last unit always prints
    line = out.getvalue().strip().splitlines()[-1]
    assert "m1 2/2 ok 1" in line and "m3 1/1 ok 1" in line and "ETA 0s" in line


def test_damaged_files_are_rebuilt_or_redone(reference: Path, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    """A truncated summary.json is rebuilt; an empty row, a `{}` row and a truncated or
    missing plan are redone; config.json = [] is refused with one line, nothing changed."""
    import shutil

    out = tmp_path / "damaged"
    shutil.copytree(reference, out)
    (out / "summary.json").write_text('{"table1": ')
    (out / "rows" / "m1" / "0000.json").write_text("")
    (out / "rows" / "m9" / "0001.json").write_text("{}")
    (out / "plans" / "m3_0000.json").write_text('{"format": "convnav-pl')
    (out / "plans" / "m1_0001.json").unlink()
    redone: list[str] = []
    run_experiment(SMALL, out, on_unit=lambda u, row, fresh: fresh and redone.append(u.key))
    assert sorted(redone) == ["rows/m1/0000", "rows/m1/0001", "rows/m3/0000", "rows/m9/0001"]
    assert _rows_without_time(out / "trials.csv") == _rows_without_time(
        reference / "trials.csv")
    assert _summary_without_time(out / "summary.json") == _summary_without_time(
        reference / "summary.json")
    (out / "config.json").write_text("[]")
    before = (out / "trials.csv").read_bytes()
    assert main(["experiment", "--trials", "2", "--seed", "3", "--methods", "m1,m9,m3",
                 "--no-extras", "--no-figures", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "is not an experiment configuration" in err and err.count("\n") == 1
    assert (out / "trials.csv").read_bytes() == before


def test_paired_tests_on_hand_made_columns() -> None:
    from convnav.experiment.tables import _paired

    a = {0: -1.0, 1: -0.5, 2: 0.3, 3: -2.0, 7: 5.0}
    b = {0: 0.0, 1: 0.0, 2: 0.0, 3: 0.0, 5: 1.0}  # trials 0-3 are joint
    out = _paired(a, b)
    assert out["n"] == 4 and out["share_lower"] == pytest.approx(0.75)
    assert out["mean_difference"] == pytest.approx((-1.0 - 0.5 + 0.3 - 2.0) / 4)
    assert 0.0 < out["wilcoxon_p"] <= 1.0
    assert _paired({0: 1.0}, {0: 2.0})["share_lower"] is None  # too few to test


def test_findings_on_hand_made_tables() -> None:
    """The smoothness finding compares the unconstrained and the D_a < 0 classes only (the
    paper's D_m < 0 class had too few successes): a rough m6 must not flip it."""
    from convnav.experiment import findings

    def t1(**j: float) -> dict[str, Any]:
        return {m: {"J_accel": {"mean": v}, "log_Ea": {"mean": -1.0}} for m, v in j.items()}

    table2 = {"m2": {"m3": 0.7, "m4": 0.9}, "m8": {"m3": 0.6, "m4": 0.8, "m9": 0.8}}
    summary = {"table1": {**t1(m2=1e-3, m3=4e-2, m4=2e-2, m8=2e-3, m10=3e-2, m11=2e-2,
                               m5=5e-2, m6=1e-3),
                          "m1": {"log_Ea": {"mean": 0.1}, "J_accel": {"mean": 1e-6}}},
               "table2": table2}
    out = {f["finding"]: f for f in findings(summary)}
    smooth = next(f for k, f in out.items() if k.startswith("T-OPT plans are smoother"))
    assert smooth["reproduced"] is True and "D_m" not in smooth["evidence"]
    assert all(f["reproduced"] is True for f in out.values())
    summary["table1"]["m8"]["J_accel"]["mean"] = 1.0  # now rougher than m10 and m11
    smooth = next(f for f in findings(summary) if f["finding"].startswith("T-OPT plans are"))
    assert smooth["reproduced"] is False
    summary["table2"]["m8"]["m9"] = 0.4
    power = next(f for f in findings(summary) if "power controller" in f["finding"])
    assert power["reproduced"] is False


def test_the_papers_rrt_star_variants_sit_beside_their_methods_in_the_tables() -> None:
    """m4b and m11b (biased extension, choice of parent only) follow m4 and m11 in Table 2,
    are compared with the paper's own m4 and m11 figures, and are run on m4's and m11's
    seeds; their presets are the paper's reading."""
    from convnav.experiment.tables import summarize, table1_md, table2_md
    from convnav.methods import SEED_OF, paper_row
    from convnav.paper import PAPER_TABLE2, TABLE2_ORDER
    from convnav.planners.presets import rrt_preset
    from convnav.planners.rrt import StarExtension

    for name, base in (("m4b", "m4"), ("m7b", "m7"), ("m11b", "m11")):
        opts = rrt_preset(name)
        assert opts.star_extension is StarExtension.BIASED and opts.rewire is False
        assert opts.constraint is rrt_preset(base).constraint
        assert SEED_OF[name] == base and paper_row(name) == base
    methods = ("m2", "m4", "m4b", "m11", "m11b")
    rows = [{"method": m, "trial": t, "success": True, "log_Ea": -i * (1.0 + 0.1 * t),
             "log_Em": 0.0, "J_accel": 1.0, "time_s": 1.0, "path_length": 1.0,
             "reason": ""} for i, m in enumerate(methods) for t in range(4)]
    s = summarize(rows, methods)
    assert s["table2_order"] == ["m2", "m4", "m4b", "m11", "m11b"]
    # every m4b value is below m4's (the method's index scales log_Ea), so its share is 1
    assert s["table2"]["m4b"]["m4"] == 1.0 and s["table2"]["m4"]["m4b"] == 0.0
    paper = table2_md(s).split("| paper |")[1].splitlines()
    idx = {m: i for i, m in enumerate(TABLE2_ORDER)}
    m4b_row = next(line for line in paper if line.startswith("| m4b |")).split(" | ")[1:]
    # the paper's m4 row, with a dash where the column is m4 itself or its variant
    want = ["-" if b in ("m4", "m4b") else f"{PAPER_TABLE2['m4'][idx[paper_row(b)]]:.2f}"
            for b in s["table2_order"]]
    assert [c.strip(" |") for c in m4b_row] == want
    assert "| m4b " in table1_md(s) and "| 94 |" in table1_md(s).split("| m4b ")[1]


def test_findings_take_the_papers_rrt_star_where_it_was_run() -> None:
    """With m4b in the tables, the T-OPT-against-RRT* findings and the smoothness finding
    cover it too; without it, the findings are those of the paper's methods alone."""
    from convnav.experiment import findings

    def t1(**j: float) -> dict[str, Any]:
        return {m: {"J_accel": {"mean": v}, "log_Ea": {"mean": -1.0}} for m, v in j.items()}

    base = t1(m2=1e-3, m3=4e-2, m4=2e-2, m8=2e-3, m10=3e-2, m11=2e-2)
    table2 = {"m2": {"m3": 0.7, "m4": 0.9, "m4b": 0.4}, "m8": {"m3": 0.6, "m4": 0.8,
                                                                "m4b": 0.45, "m9": 0.8}}
    without = {f["finding"] for f in findings({"table1": base, "table2": table2})}
    assert not any("m4b" in f for f in without)
    out = {f["finding"]: f for f in findings(
        {"table1": {**base, **t1(m4b=1e-4, m11b=2e-2)}, "table2": table2})}
    assert out["T-OPT m2 has the smaller E_a than m4b in most paired trials"][
        "reproduced"] is False
    smooth = next(f for k, f in out.items() if k.startswith("T-OPT plans are smoother"))
    assert smooth["reproduced"] is False and "m4b 0.0001" in smooth["evidence"]
