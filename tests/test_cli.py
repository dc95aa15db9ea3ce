"""The convnav command line: outputs, exit codes, one-line errors."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from convnav.cli import main
from convnav.planfile import read_plan


def test_plan_shortest_then_simulate_json(tmp_path: Path, capsys) -> None:
    out = tmp_path / "p.json"
    assert main(["plan", "--method", "shortest", "--start", "-1.5", "0.3",
                 "--goal", "1.2", "2.0", "--out", str(out)]) == 0
    plan = read_plan(out)
    assert plan.method == "shortest" and len(plan.segments) == 49
    assert plan.segments.p.tolist() == [1.0] * 49
    capsys.readouterr()
    assert main(["simulate", str(out), "--json"]) == 0
    obj = json.loads(capsys.readouterr().out)
    assert {"E_a", "E_m", "J_accel", "goal_reached", "end"} <= set(obj)
    assert obj["goal_reached"] is True and len(obj["end"]) == 2
    assert main(["simulate", str(out), "--particles", "8"]) == 0
    text = capsys.readouterr().out
    assert "E_a" in text and "goal_reached" in text and "J_accel" in text


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["simulate", "missing.json"], "plan file not found"),
        (["simulate", "{plan}", "--particles", "1"], "--particles must be"),
        (["simulate", "{plan}", "--rtol", "nan"], "must be finite"),
        (["plan", "--method", "shortest", "--start", "9", "0", "--goal", "0", "1",
          "--out", "x.json"], "--start [9.0, 0.0] lies outside the map"),
        (["plan", "--method", "warp", "--start", "0", "0", "--goal", "0", "1",
          "--out", "x.json"], "invalid choice"),
        (["plan", "--method", "shortest", "--start", "0", "1", "--goal", "0", "2",
          "--n", "1", "--out", "x.json"], "--n (waypoints) must be"),
        (["plan", "--method", "shortest", "--start", "0", "1", "--goal", "0", "2",
          "--dt", "-1", "--out", "x.json"], "--dt must be"),
        (["bogus"], "invalid choice"),
    ],
)
def test_bad_input_exits_2_with_one_line(argv, needle, tmp_path: Path, capsys) -> None:
    plan = tmp_path / "p.json"
    plan.write_text(json.dumps({"format": "convnav-plan/1", "hill": {"kind": "paper"},
                                "start": [0, 1], "goal": [0, 1.5],
                                "segments": {"theta": [0], "p": [1], "alpha": [0.1],
                                             "duration": [1]}}))
    argv = [a.replace("{plan}", str(plan)) for a in argv]
    argv = [str(tmp_path / a) if a.endswith(".json") and not a.startswith("/") else a
            for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err
    # One line, one prefix: "convnav: error: ..." or "convnav plan: error: ...".
    assert err.count("\n") == 1 and re.match(r"convnav( [a-z]+)?: error: ", err)
    assert err.count("error:") == 1
    assert not (tmp_path / "x.json").exists()


def test_malformed_plan_file(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "convnav-plan/1", "hill": {"kind": "paper"}, "start": [0, NaN]}')
    assert main(["simulate", str(bad)]) == 2
    assert "NaN" in capsys.readouterr().err


def test_console_script_runs_without_traceback(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "convnav", "simulate", str(tmp_path / "no.json")],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and proc.stderr.count("\n") == 1


def test_plan_topt_writes_a_converged_plan(tmp_path: Path, capsys) -> None:
    out = tmp_path / "m2.json"
    assert main(["plan", "--method", "m2", "--start", "-1.5", "0.3", "--goal", "1.2", "2.0",
                 "--out", str(out), "--json"]) == 0
    obj = json.loads(capsys.readouterr().out)
    assert obj["status"] == "converged" and obj["feasible"] is True
    assert obj["goal_reached"] is True and obj["E_a"] < 1.0
    plan = read_plan(out)
    assert plan.method == "m2" and len(plan.segments) == 49
    assert plan.meta["solve"]["backend"] == "ipopt"


def test_plan_rrt_writes_a_found_plan(tmp_path: Path, capsys) -> None:
    out = tmp_path / "b.json"
    assert main(["plan", "--method", "b-rrt", "--start", "-1.5", "0.3", "--goal", "-1.2",
                 "0.6", "--seed", "1", "--out", str(out), "--json"]) == 0
    obj = json.loads(capsys.readouterr().out)
    assert obj["found"] is True and obj["goal_reached"] is True and obj["tree_size"] > 1
    assert read_plan(out).meta["planner"] == "b-rrt"


@pytest.mark.parametrize(
    "argv",
    [
        # D_m < 0 with p = 1 is impossible (Lemma 1): T-OPT reports it without a solve.
        ["plan", "--method", "topt", "--mode", "dm", "--p-fixed", "1"],
        # One iteration cannot reach a goal 1.7 away.
        ["plan", "--method", "b-rrt", "--max-iter", "1"],
    ],
)
def test_no_plan_found_exits_1_and_writes_nothing(argv: list[str], tmp_path: Path,
                                                  capsys) -> None:
    out = tmp_path / "none.json"
    assert main([*argv, "--start", "-1.5", "0.3", "--goal", "1.2", "1.0",
                 "--out", str(out)]) == 1
    text = capsys.readouterr().out
    assert ("no feasible plan" in text or "no path found" in text)
    assert "nothing written" in text and not out.exists()
