"""Hostile input, second round: experiment folders, calibration files, figures and grids that
another user (or a careless one) prepared. Every case: exit 2 (or the documented outcome),
one line on stderr, no traceback, nothing of the user's changed, nothing written outside the
folder asked for, in bounded time. (The compile cache's trust rule is tested in
tests/test_codegen.py; the bounded .npy header in tests/test_dem.py.)"""

from __future__ import annotations

import json
import os
import shutil
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from convnav.experiment import ExperimentConfig, run_experiment
from tests.problems import FAST_FLAGS, fast_swarm
from tests.test_hostile import _fingerprint, _refused
from validation.cli import main as vmain
from validation.experiment import PhysicsExperimentError, run_physics_experiment

CONFIG = ExperimentConfig(trials=2, seed=1608, methods=("m1", "m9"), extras=False)
OPTIONS = fast_swarm(particles=3, target_speed_mps=0.6)


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("hostile") / "exp"
    run_experiment(CONFIG, out)
    return out


@pytest.fixture
def exp(base: Path, tmp_path: Path) -> Path:
    d = tmp_path / "exp"
    shutil.copytree(base, d)
    return d


def _snapshot(root: Path) -> dict[str, tuple[Any, ...]]:
    return {str(p.relative_to(root)): _fingerprint(p) for p in sorted(root.rglob("*"))}


def test_method_names_from_the_folder_never_become_paths_outside_it(
        exp: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = json.loads((exp / "config.json").read_text())
    cfg["methods"] = ["a/../../../escape"]
    (exp / "config.json").write_text(json.dumps(cfg))
    before = _snapshot(exp.parent)
    _refused(["experiment", str(exp), *FAST_FLAGS], capsys, "not a method name", vmain)
    assert _snapshot(exp.parent) == before


@pytest.mark.parametrize("what", ["config.json", "trials.csv", "physics.csv", "row",
                                  "calibration", "zero"])
def test_a_fifo_or_device_is_never_read(exp: Path, what: str,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["experiment", str(exp), *FAST_FLAGS]
    if what in ("config.json", "trials.csv"):
        (exp / what).unlink()
        os.mkfifo(exp / what)
        needle = "not a regular file" if what == "config.json" else "no config.json and"
        if what == "trials.csv":
            needle = "not a regular file"
            os.replace(exp / what, exp / "t.fifo")
            (exp / what).symlink_to(exp / "t.fifo")
    elif what == "physics.csv":
        (exp / "physics").mkdir()
        os.mkfifo(exp / "physics" / "physics.csv")
        needle = "not a physics table"
    elif what == "row":
        (exp / "physics" / "rows" / "m1").mkdir(parents=True)
        os.mkfifo(exp / "physics" / "rows" / "m1" / "0000.json")
        needle = "not a regular file"  # read as damaged, then its rewrite is refused
    elif what == "calibration":
        os.mkfifo(exp / "cal.json")
        argv += ["--calibration", str(exp / "cal.json")]
        needle = "not a regular file"
    else:
        argv += ["--calibration", "/dev/zero"]
        needle = "not a regular file"
    done = threading.Event()
    rc: list[int] = []

    def run() -> None:
        rc.append(vmain(argv))
        done.set()

    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    assert done.wait(20.0), f"{what}: the command hung"
    assert rc == [2]
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1 and "Traceback" not in err, err


@pytest.mark.parametrize(
    ("prepare", "needle"),
    [
        (lambda d: shutil.rmtree(d), "is not a folder"),
        (lambda d: (shutil.rmtree(d), d.write_text("x")), "is not a folder"),
        (lambda d: (shutil.rmtree(d), d.mkdir()), "no config.json and trials.csv"),
        (lambda d: (d / "config.json").write_text("{garbage"), "not valid JSON"),
        (lambda d: (d / "config.json").write_text("[1, 2]"), "is not an experiment"),
        (lambda d: (d / "config.json").write_text("[" * 100_000 + "]" * 100_000),
         "nested too deeply"),
        (lambda d: (d / "trials.csv").write_text("method,trial,success\nm1,0"),
         "truncated or malformed"),
        (lambda d: (d / "trials.csv").write_text("method,trial,success\nm1,zero,1\n"),
         "`trial` is 'zero'"),
    ],
)
def test_a_damaged_folder_is_one_line_and_exit_2(exp: Path, prepare: Any, needle: str,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    prepare(exp)
    _refused(["experiment", str(exp), *FAST_FLAGS], capsys, needle, vmain)


def test_a_truncated_trials_table_is_one_line_in_figures_too(
        exp: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (exp / "trials.csv").write_text("method,trial,success,log_Ea\nm1,0,1")
    _refused(["figures", str(exp)], capsys, "truncated or malformed")


def test_deep_json_in_a_calibration_file_is_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    plan = str(Path(__file__).parent / "data" / "straight_p2.json")
    _refused(["compare", plan, "--calibration", str(deep), *FAST_FLAGS], capsys,
             "nested too deeply", vmain)


def test_figures_never_write_through_a_link(exp: Path, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    target = tmp_path / "precious.png"
    target.write_bytes(b"keep me")
    (exp / "figures").mkdir(exist_ok=True)
    link = exp / "figures" / "fig2_map.png"
    link.unlink(missing_ok=True)
    link.symlink_to(target)
    before = _fingerprint(target), _fingerprint(link)
    _refused(["figures", str(exp)], capsys, "symbolic link")
    assert (_fingerprint(target), _fingerprint(link)) == before


def test_outputs_are_checked_before_the_work(exp: Path, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    fifo = tmp_path / "cal.fifo"
    os.mkfifo(fifo)
    _refused(["calibrate", "--out", str(fifo), *FAST_FLAGS], capsys, "not a regular file",
             vmain)
    (exp / "physics").mkdir()
    (exp / "physics" / "rows").write_text("a file where the rows go")
    t = time.perf_counter()
    _refused(["experiment", str(exp), *FAST_FLAGS], capsys, "physics/rows", vmain)
    assert time.perf_counter() - t < 5.0  # refused before any rollout


def test_damaged_or_misplaced_rows_are_redone_and_the_table_stays_whole(
        exp: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run_physics_experiment(exp, options=OPTIONS)
    rows = exp / "physics" / "rows"
    good = json.loads((rows / "m1" / "0000.json").read_text())
    (rows / "m1" / "0000.json").write_text(json.dumps({**good, "phys_log_Ea": "nan!"}))
    (rows / "m9" / "0001.json").write_text(json.dumps({**good}))  # claims m1 trial 0
    redone: list[str] = []
    run_physics_experiment(exp, options=OPTIONS,
                           on_unit=lambda u, row, fresh: fresh and redone.append(u.key))
    assert sorted(redone) == ["rows/m1/0000", "rows/m9/0001"]
    assert json.loads((rows / "m9" / "0001.json").read_text())["method"] == "m9"
    # a rerun on one method keeps the folder's whole table
    run_physics_experiment(exp, methods=["m1"], options=OPTIONS)
    table = (exp / "physics" / "physics.csv").read_text().splitlines()
    assert len(table) == 5 and any(line.startswith("m9,") for line in table)


def test_a_second_run_on_the_same_folder_is_refused(exp: Path) -> None:
    from validation.experiment import PhysicsStore

    store = PhysicsStore(exp)
    with store.lock(), pytest.raises(PhysicsExperimentError, match="in use by another"):
        run_physics_experiment(exp, options=OPTIONS)


def test_an_interrupted_physics_experiment_says_what_it_kept(
        exp: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    import validation.experiment as vexp

    def interrupted(*_a: Any, **_k: Any) -> Any:
        raise KeyboardInterrupt

    monkeypatch.setattr(vexp, "run_physics_unit", interrupted)
    assert vmain(["experiment", str(exp), "--jobs", "1", *FAST_FLAGS]) == 130
    err = capsys.readouterr().err
    assert "finished rollouts are kept" in err and "nothing was written" not in err


def test_a_missing_calibration_file_warns_once(exp: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    assert vmain(["experiment", str(exp), "--particles", "3", "--speed", "0.6", "--methods",
                  "m1", "--trials", "1", "--calibration", str(exp / "absent.json"),
                  *FAST_FLAGS]) == 0
    err = capsys.readouterr().err
    assert err.count("no calibration file") == 1


def test_a_cliff_is_refused_by_the_testbed(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    plan = json.loads((Path(__file__).parent / "data" / "straight_p2.json").read_text())
    cliff = [[0.0] * 8 for _ in range(4)] + [[1e6] * 8 for _ in range(4)]
    plan["hill"] = {"kind": "grid", "heights": cliff, "x": [-2, 2], "y": [0, 2.5]}
    plan.pop("waypoints", None)
    (tmp_path / "cliff.json").write_text(json.dumps(plan))
    _refused(["compare", str(tmp_path / "cliff.json"), *FAST_FLAGS], capsys,
             "cliffs for the testbed", vmain)


def test_init_from_another_hill_is_refused(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    from tests.problems import write_small_dem

    spec = write_small_dem(tmp_path)
    init = str(Path(__file__).parent / "data" / "convergent_topt_m2.json")  # the paper hill
    _refused(["plan", "--method", "m2", "--hill", str(spec), "--start", "20", "14", "--goal",
              "36", "22", "--init", init, "--out", str(tmp_path / "p.json")], capsys,
             "on another hill")
    assert not (tmp_path / "p.json").exists()
