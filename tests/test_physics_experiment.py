"""python -m validation experiment: a small physics experiment end to end (2 short trials, 2
cheap methods, 5 robots): rows, columns, verdicts, table; resume does only what is
missing; a changed plan or a damaged physics.csv is refused with one line, nothing
overwritten."""

from __future__ import annotations

import csv
import hashlib
import json
from pathlib import Path
from typing import Any

import pytest

from convnav.experiment import ExperimentConfig, run_experiment
from tests.problems import FAST_FLAGS, fast_swarm
from validation.cli import main
from validation.experiment import PHYSICS_COLUMNS, run_physics_experiment

# Seed 1608 draws two pairs 0.28-0.29 apart, well inside the map: short rollouts.
CONFIG = ExperimentConfig(trials=2, seed=1608, methods=("m1", "m9"), extras=False)
OPTIONS = fast_swarm(particles=5, target_speed_mps=0.6)  # short rollouts


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("phys") / "exp"
    run_experiment(CONFIG, out)
    return out


def _digest(d: Path) -> dict[str, str]:
    return {str(p.relative_to(d)): hashlib.md5(p.read_bytes()).hexdigest()
            for p in sorted(d.rglob("*")) if p.is_file() and p.suffix != ".png"}


def test_rows_verdicts_table_and_resume(folder: Path) -> None:
    seen: list[tuple[str, bool]] = []

    def stop_after_one(unit: Any, row: dict[str, Any], fresh: bool) -> None:
        seen.append((unit.key, fresh))
        if fresh:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_physics_experiment(folder, options=OPTIONS, on_unit=stop_after_one)
    assert len(list((folder / "physics" / "rows").rglob("*.json"))) == 1
    redone: list[str] = []
    summary = run_physics_experiment(
        folder, options=OPTIONS, on_unit=lambda u, row, fresh: fresh and redone.append(u.key))
    assert len(redone) == 3 and seen[0][0] not in redone  # only what was missing
    with open(folder / "physics" / "physics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == PHYSICS_COLUMNS and len(rows) == 4
    for r in rows:
        assert r["verdict"] in ("agrees", "below_resolution", "disagrees")
        assert r["invalid"] == ""
        # These short plans are far above any floor: physics agrees with kinematics.
        assert abs(float(r["phys_log_Ea"]) - float(r["kin_log_Ea"])) < 0.15
        assert r["verdict"] == "agrees"
    assert summary["methods"]["m1"]["verdicts"]["agrees"] == 2
    table = (folder / "physics" / "table.md").read_text()
    assert "| m9 | 2 |" in table and "## Findings" in table
    assert (folder / "physics" / "figures" / "kinematic_vs_physics_Ea.png").exists()
    before = _digest(folder / "physics")
    run_physics_experiment(folder, options=OPTIONS)  # an identical rerun changes nothing
    after = _digest(folder / "physics")
    before.pop("summary.json"), after.pop("summary.json")  # holds this run's wall time
    assert after == before


def test_a_changed_plan_or_a_damaged_table_is_refused(folder: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    import shutil

    d = tmp_path / "copy"
    shutil.copytree(folder, d)
    if not (d / "physics" / "physics.csv").exists():
        run_physics_experiment(d, options=OPTIONS)
    plan = d / "plans" / "m1_0000.json"
    obj = json.loads(plan.read_text())
    obj["meta"]["edited"] = True
    plan.write_text(json.dumps(obj))
    before = _digest(d / "physics")
    assert main(["experiment", str(d), "--particles", "5", "--speed", "0.6", *FAST_FLAGS]) == 2
    err = capsys.readouterr().err
    assert "changed since its physics row" in err and err.count("\n") == 1
    assert _digest(d / "physics") == before
    shutil.copy(folder / "plans" / "m1_0000.json", plan)
    (d / "physics" / "physics.csv").write_text("method,trial\nm1,0\n")
    before = _digest(d / "physics")
    assert main(["experiment", str(d), "--particles", "5", "--speed", "0.6", *FAST_FLAGS]) == 2
    err = capsys.readouterr().err
    assert "is not a physics table" in err and err.count("\n") == 1
    assert _digest(d / "physics") == before


def test_the_dask_executor_gives_the_process_pool_rows(folder: Path, tmp_path: Path) -> None:
    import shutil

    distributed = pytest.importorskip("distributed")
    rows = {}
    for name in ("process", "dask"):
        d = tmp_path / name
        shutil.copytree(folder, d, ignore=shutil.ignore_patterns("physics"))
        if name == "dask":
            with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                          dashboard_address=":0") as cluster:
                run_physics_experiment(d, methods=["m1"], trials=1, options=OPTIONS,
                                       executor="dask", scheduler=cluster.scheduler_address)
        else:
            run_physics_experiment(d, methods=["m1"], trials=1, options=OPTIONS)
        with open(d / "physics" / "physics.csv", newline="") as f:
            rows[name] = [{k: v for k, v in r.items() if k not in ("wall_s", "realtime_factor")}
                          for r in csv.DictReader(f)]
    assert rows["dask"] == rows["process"] and len(rows["dask"]) == 1
