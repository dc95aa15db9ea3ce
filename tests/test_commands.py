"""The command lines' self-description: --version, ``convnav methods``, and help that states
units, bounds, defaults and exit codes."""

from __future__ import annotations

import re

import mujoco
import pytest

import convnav
from convnav.cli import main
from convnav.methods import DESCRIPTIONS, EXTRA_METHODS, METHODS, describe_method
from validation.cli import main as vmain


def _exit_output(fn, argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        fn(argv)
    assert exc.value.code == 0
    return capsys.readouterr().out


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    assert _exit_output(main, ["--version"], capsys).strip() == f"convnav {convnav.__version__}"
    out = _exit_output(vmain, ["--version"], capsys)
    assert convnav.__version__ in out and mujoco.__version__ in out


def test_methods_lists_every_method_once_with_its_origin(
        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["methods"]) == 0
    out = capsys.readouterr().out
    names = re.findall(r"^  (\S+) ", out, flags=re.MULTILINE)
    assert names == [*METHODS, *EXTRA_METHODS, "straight"]
    assert set(names) == set(DESCRIPTIONS)
    for name in names:
        assert describe_method(name) in out
    assert "m4b" in out and "reading of the paper" in describe_method("m4b")
    assert describe_method("m2") .endswith("[paper]")
    assert describe_method("m2e").endswith("[extension]")


@pytest.mark.parametrize("fn,argv,codes", [
    (main, ["plan", "--help"], ("0 success", "1 a planner", "2 bad input")),
    (main, ["experiment", "--help"], ("0 success", "2 bad input")),
    (vmain, ["compare", "--help"], ("0 every robot", "1 some robots", "2 bad input")),
    (vmain, ["calibrate", "--help"], ("0 every robot", "2 bad input")),
])
def test_help_states_exit_codes(fn, argv: list[str], codes: tuple[str, ...],
                                capsys: pytest.CaptureFixture[str]) -> None:
    out = " ".join(_exit_output(fn, argv, capsys).split())
    assert "exit status:" in out
    for code in codes:
        assert code in out


def test_help_states_units_and_bounds(capsys: pytest.CaptureFixture[str]) -> None:
    plan = " ".join(_exit_output(main, ["plan", "--help"], capsys).split())
    for text in ("start point in plan units", "[-2, 2] x [0, 2.5]", "dt [s]", "2 to 2000",
                 "[-10, p-max]", "time budget [s]"):
        assert text in plan
    rollout = " ".join(_exit_output(vmain, ["rollout", "--help"], capsys).split())
    for text in ("[m/s]", "[0.01, 2]", "3 to 1000", "settle", "[0, 60]"):
        assert text in rollout


def test_library_field_names_become_flags(capsys: pytest.CaptureFixture[str],
                                          tmp_path) -> None:
    out = tmp_path / "p.json"
    assert main(["plan", "--method", "m2", "--start", "-1.5", "0.3", "--goal", "1.2", "2",
                 "--p-max", "50", "--out", str(out)]) == 2
    assert capsys.readouterr().err.strip() == (
        "convnav: error: --p-max must be in [-10, 10], got 50")
    assert not out.exists()
