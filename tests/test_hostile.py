"""Hostile input and the filesystem: every case ends with exit 2 (or the documented outcome),
one line on stderr, no traceback, nothing of the user's changed, in bounded time."""

from __future__ import annotations

import hashlib
import json
import os
import stat
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from convnav.cli import main
from convnav.errors import ConvnavError, InvalidParameterError
from convnav.planfile import parse_plan
from convnav.simulate import simulate

DATA = Path(__file__).resolve().parent / "data"
START_GOAL = ["--start", "-1.5", "0.3", "--goal", "-1.0", "0.8"]


def _plan_dict(**segments: float) -> dict[str, Any]:
    seg = {"theta": 0.3, "p": 1.0, "alpha": 0.01, "duration": 1.0, **segments}
    return {"format": "convnav-plan/1", "hill": {"kind": "paper"}, "start": [0.0, 1.0],
            "goal": [0.2, 1.2], "segments": {k: [v] * 9 for k, v in seg.items()}}


def _fingerprint(path: Path) -> tuple[Any, ...]:
    """What must not change: the kind of file, its mode, its content (links not followed)."""
    st_ = os.lstat(path)
    body = hashlib.md5(path.read_bytes()).hexdigest() if stat.S_ISREG(st_.st_mode) else ""
    link = os.readlink(path) if stat.S_ISLNK(st_.st_mode) else ""
    return (stat.S_IFMT(st_.st_mode), stat.S_IMODE(st_.st_mode), body, link)


def _refused(argv: list[str], capsys: pytest.CaptureFixture[str], needle: str,
             entry: Any = main) -> None:
    t = time.perf_counter()
    assert entry(argv) == 2
    assert time.perf_counter() - t < 10.0
    err = capsys.readouterr().err
    assert needle in err, err
    assert err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.parametrize(
    ("segments", "needle"),
    [
        ({"alpha": 1.0, "duration": 10.0}, "leaves the hill's domain"),
        ({"duration": 1e12}, "leaves the hill's domain"),
        ({"p": -1e6}, "segment 0"),
        ({"alpha": 0.1, "duration": 50.0}, "leaves the hill's domain"),
    ],
)
def test_a_plan_that_runs_away_is_stopped_and_named(
        segments: dict[str, float], needle: str, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "p.json"
    path.write_text(json.dumps(_plan_dict(**segments)))
    _refused(["simulate", str(path)], capsys, needle)


def test_a_particle_circle_off_the_map_is_refused(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "p.json"
    path.write_text(json.dumps({**_plan_dict(), "uncertainty_radius": 1e6}))
    _refused(["simulate", str(path)], capsys, "`uncertainty_radius`")


def _special_outputs(tmp_path: Path) -> dict[str, Path]:
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    target = tmp_path / "target.json"
    target.write_text("keep me\n")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    folder = tmp_path / "folder"
    folder.mkdir()
    afile = tmp_path / "afile"
    afile.write_text("x")
    return {"fifo": fifo, "link": link, "target": target, "folder": folder, "afile": afile}


@pytest.mark.parametrize(
    ("out", "needle"),
    [
        ("fifo", "not a regular file"),
        ("link", "symbolic link"),
        ("folder", "is a folder"),
        ("folder/", "ends in a separator"),
        ("afile/under.json", "is not a folder"),
        ("", "is empty"),
        ("/dev/null", "not a regular file"),
        ("/proc/convnav_plan.json", "cannot create files"),
    ],
)
def test_out_never_replaces_what_is_there(out: str, needle: str, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    things = _special_outputs(tmp_path)
    before = {k: _fingerprint(p) for k, p in things.items()}
    dev = _fingerprint(Path("/dev/null"))
    arg = out if out.startswith("/") or not out else str(tmp_path / out)
    if out in things:
        arg = str(things[out])
    if out.endswith("/"):
        arg = str(tmp_path / out.rstrip("/")) + "/"
    _refused(["plan", "--method", "shortest", *START_GOAL, "--out", arg], capsys, needle)
    assert {k: _fingerprint(p) for k, p in things.items()} == before
    assert _fingerprint(Path("/dev/null")) == dev


def test_an_existing_plan_keeps_its_mode_and_a_new_one_follows_the_umask(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    old = tmp_path / "old.json"
    old.write_text("{}")
    old.chmod(0o640)
    assert main(["plan", "--method", "shortest", *START_GOAL, "--out", str(old)]) == 0
    assert stat.S_IMODE(old.stat().st_mode) == 0o640
    umask = os.umask(0o027)
    try:
        new = tmp_path / "new.json"
        assert main(["plan", "--method", "shortest", *START_GOAL, "--out", str(new)]) == 0
    finally:
        os.umask(umask)
    assert stat.S_IMODE(new.stat().st_mode) == 0o640
    capsys.readouterr()


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["plan", "--method", "shortest", *START_GOAL, "--dt", "1e300"], "--dt must be"),
        (["plan", "--method", "shortest", *START_GOAL, "--n", "1000000"], "--n (waypoints)"),
        (["plan", "--method", "b-rrt", *START_GOAL, "--seed", "-5"], "--seed must be"),
        (["plan", "--method", "b-rrt", *START_GOAL, "--candidates", "1000000"],
         "--candidates must be"),
        (["plan", "--method", "topt", *START_GOAL, "--bias", "1"],
         "--bias does not apply to --method topt"),
        (["plan", "--method", "b-rrt", *START_GOAL, "--mode", "dm"],
         "--mode does not apply"),
        (["plan", "--method", "shortest", *START_GOAL, "--p-fixed", "1"],
         "--p-fixed does not apply"),
        (["plan", "--method", "topt", *START_GOAL, "--p-fixed", "1", "--p-min", "0"],
         "--p-fixed cannot be combined"),
    ],
)
def test_out_of_range_and_misplaced_flags_are_refused(
        argv: list[str], needle: str, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "p.json"
    _refused([*argv, "--out", str(out)], capsys, needle)
    assert not out.exists()


def test_numbers_that_look_like_flags_are_numbers(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "p.json"
    assert main(["plan", "--method", "shortest", "--start", "-2e-1", "1", "--goal", "0.3",
                 "1.5", "--out", str(out)]) == 0
    capsys.readouterr()


def test_plan_on_any_hill_from_a_spec(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    x, y = np.meshgrid(np.linspace(0, 2, 21), np.linspace(0, 1, 11))
    np.save(tmp_path / "h.npy", 0.3 * x + 0.2 * np.sin(2 * y) + 0.1 * x * y)
    spec = tmp_path / "hill.json"
    spec.write_text(json.dumps({"kind": "grid", "path": "h.npy", "x": [0, 2], "y": [0, 1]}))
    out = tmp_path / "p.json"
    for method in ("shortest", "m1", "b-rrt"):
        assert main(["plan", "--method", method, "--hill", str(spec), "--start", "0.2", "0.2",
                     "--goal", "0.5", "0.4", "--out", str(out)]) == 0
        assert json.loads(out.read_text())["hill"]["kind"] == "grid"
    capsys.readouterr()


def _grid_spec(tmp_path: Path, heights: Any = None, **extra: Any) -> dict[str, Any]:
    spec: dict[str, Any] = {"kind": "grid", "x": [0, 2], "y": [0, 1]}
    if heights is not None:
        spec["heights"] = heights
    spec.update(extra)
    return spec


@pytest.mark.parametrize(
    ("case", "needle"),
    [
        ("digits400", "integer literal of 400 digits"),
        ("digits5000", "integer literal of 5000 digits"),
        ("nested", "nested too deeply"),
        ("degree", "must be the integer 3 or 5"),
        ("strings", "must be real numbers"),
        ("complex", "must be real numbers"),
        ("constant", "has no slope"),
        ("zero", "has no slope"),
        ("segments", "more than the 100000"),
        ("not_npy", "must end in .npy"),
        ("pickle", "no .npy header"),
    ],
)
def test_malformed_plans_and_hills_are_refused(case: str, needle: str, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    ramp = (np.add.outer(np.arange(6.0), np.arange(11.0)) * 0.1).tolist()
    d = _plan_dict()
    text = None
    if case.startswith("digits"):
        n = int(case[6:])
        text = json.dumps(d).replace('"alpha": [0.01', '"alpha": [' + "1" * n, 1)
    elif case == "nested":
        text = json.dumps(d)[:-1] + ', "meta": ' + '{"a": ' * 100_000 + "1" + "}" * 100_001
    elif case == "degree":
        d["hill"] = _grid_spec(tmp_path, ramp, degree=5.0)
    elif case == "strings":
        np.save(tmp_path / "s.npy", np.array([["a"] * 11] * 6))
        d["hill"] = _grid_spec(tmp_path, path="s.npy")
    elif case == "complex":
        np.save(tmp_path / "c.npy", np.array(ramp) * (1 + 1j))
        d["hill"] = _grid_spec(tmp_path, path="c.npy")
    elif case in ("constant", "zero"):
        d["hill"] = _grid_spec(tmp_path, [[0.0 if case == "zero" else 2.0] * 11] * 6)
    elif case == "segments":
        d["segments"] = {k: [v[0]] * 100_001 for k, v in d["segments"].items()}
    elif case == "not_npy":
        d["hill"] = _grid_spec(tmp_path, path="/etc/hostname")
    elif case == "pickle":
        (tmp_path / "p.npy").write_text("not an array")
        d["hill"] = _grid_spec(tmp_path, path="p.npy")
    if case in ("degree", "strings", "complex", "constant", "zero", "not_npy", "pickle"):
        d["start"], d["goal"] = [0.5, 0.5], [1.0, 0.6]
    path = tmp_path / "plan.json"
    path.write_text(text if text is not None else json.dumps(d))
    _refused(["simulate", str(path)], capsys, needle)


def test_fifos_are_never_opened_for_reading(tmp_path: Path) -> None:
    """A plan file or a grid file that is a FIFO would block a reader forever."""
    fifo = tmp_path / "grid.npy"
    os.mkfifo(fifo)
    d = {**_plan_dict(), "hill": {"kind": "grid", "path": str(fifo), "x": [0, 2],
                                  "y": [0, 1]}, "start": [0.5, 0.5], "goal": [1.0, 0.6]}
    (tmp_path / "plan.json").write_text(json.dumps(d))
    os.mkfifo(tmp_path / "plan_fifo.json")
    for plan in ("plan.json", "plan_fifo.json"):
        r = subprocess.run([sys.executable, "-m", "convnav", "simulate", str(tmp_path / plan)],
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and "not a regular file" in r.stderr
        assert r.stderr.count("\n") == 1


def test_experiment_and_figures_outputs_are_checked_first(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    afile = tmp_path / "afile"
    afile.write_text("x")
    before = _fingerprint(afile)
    _refused(["experiment", "--trials", "1", "--methods", "m1", "--out", str(afile)], capsys,
             "is not a folder")
    assert _fingerprint(afile) == before
    _refused(["experiment", "--trials", "1000000", "--methods", "m1", "--out",
              str(tmp_path / "e")], capsys, "--trials must be")
    d = tmp_path / "exp"
    d.mkdir()
    (d / "summary.json").write_text("{}")
    (d / "trials.csv").write_text("method,trial\n")
    (d / "figures").write_text("a file")
    _refused(["figures", str(d)], capsys, "is not a folder")


def test_validation_bounds_and_recording_paths(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    from validation.cli import main as vmain

    plan = str(DATA / "straight_p2.json")
    # messages name the flags, never the library's fields
    _refused(["rollout", plan, "--particles", "100000"], capsys, "--particles must be",
             vmain)
    _refused(["rollout", plan, "--settle", "1e9"], capsys, "--settle must be", vmain)
    _refused(["rollout", plan, "--speed", "1e-9"], capsys, "--speed must be", vmain)
    _refused(["compare", plan, "--timestep", "0.003"], capsys,
             "--timestep must divide the control period", vmain)
    _refused(["calibrate", "--timestep", "-1"], capsys, "--timestep must be", vmain)
    _refused(["calibrate", "--max-plans", "1"], capsys, "--max-plans must be", vmain)
    _refused(["calibrate", "--threshold", "nan"], capsys, "--threshold: must be finite", vmain)
    fifo = tmp_path / "journal.jsonl"
    os.mkfifo(fifo)  # a FIFO as the journal is refused before any planning, never opened
    _refused(["calibrate", "--journal", str(fifo), "--out", str(tmp_path / "cal.json")],
             capsys, "--journal", vmain)
    assert not (tmp_path / "cal.json").exists()
    _refused(["record", plan, "--out", "/proc/convnav.rrd"], capsys, "cannot create files",
             vmain)


def test_help_is_plain_text(capsys: pytest.CaptureFixture[str]) -> None:
    for argv in (["--help"], ["plan", "--help"]):
        with pytest.raises(SystemExit):
            main(argv)
        assert "``" not in capsys.readouterr().out


def test_interrupting_simulate_says_nothing_of_experiments(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    import convnav.simulate

    def interrupted(*_a: Any, **_k: Any) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(convnav.simulate, "simulate", interrupted)
    assert main(["simulate", str(DATA / "straight_p2.json")]) == 130
    err = capsys.readouterr().err
    assert "interrupted" in err and "experiment" not in err


NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, -1e-300, 1e300, -1e300, 1e6, -1e6, 2**63, -(2**63)]),
    st.integers(min_value=-(10**30), max_value=10**30),
)
VALUES = st.one_of(NUMBERS, st.text(max_size=5), st.none(), st.booleans(),
                   st.lists(NUMBERS, max_size=3), st.dictionaries(st.text(max_size=3), NUMBERS,
                                                                   max_size=2))
FIELDS = ["start", "goal", "goal_half_width", "uncertainty_radius", "segments.theta",
          "segments.p", "segments.alpha", "segments.duration", "segments.theta[0]",
          "segments.p[0]", "segments.alpha[0]", "segments.duration[0]", "waypoints", "hill",
          "method", "meta", "format", "extra"]


def test_a_radius_the_integrator_cannot_resolve_is_refused() -> None:
    # found by the fuzz below: r = 1e-300 made pi r^2 underflow to 0 (ZeroDivisionError)
    for r in (1e-300, 5e-9):
        with pytest.raises(InvalidParameterError, match=r"`uncertainty_radius` must be .* atol"):
            simulate(replace(parse_plan(json.dumps(_plan_dict())), uncertainty_radius=r),
                     particles=3)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(edits=st.lists(st.tuples(st.sampled_from(FIELDS), VALUES), min_size=1, max_size=3))
def test_fuzzed_plans_give_a_result_or_one_clear_error(edits: list[tuple[str, Any]]) -> None:
    d = _plan_dict()
    for field, value in edits:
        if field.startswith("segments."):
            name = field[9:]
            if name.endswith("[0]"):
                arr = d["segments"].get(name[:-3])
                if isinstance(arr, list) and arr:
                    arr[0] = value
            else:
                d["segments"][name] = value
        else:
            d[field] = value
    text = json.dumps(d, allow_nan=True)
    t = time.perf_counter()
    try:
        plan = parse_plan(text)
        simulate(plan, particles=3)
    except ConvnavError as exc:
        assert str(exc) and "\n" not in str(exc)
    assert time.perf_counter() - t < 10.0
