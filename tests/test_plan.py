"""convnav-plan/1: round trips, and every rule of PLAN_FORMAT.md broken once."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from convnav.errors import PlanFormatError
from convnav.plan import Plan, Segments
from convnav.planfile import parse_plan, plan_from_dict, read_plan, write_plan
from convnav.planners.shortest import straight_line_plan
from tests.problems import PAPER, example_plan_dict, random_plan


def test_example_from_the_format_document_reads() -> None:
    plan = plan_from_dict(example_plan_dict())
    assert len(plan.segments) == 2
    assert plan.start == (-1.5, 0.3) and plan.method == "m2"
    assert plan.waypoints is not None and plan.waypoints.shape == (3, 2)


def test_round_trip_is_exact(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    plan = random_plan(rng, k=9)
    plan = Plan(**{**plan.__dict__, "meta": {"solver": {"iterations": 3, "ok": True}}})
    path = write_plan(plan, tmp_path / "sub" / "p.json")
    back = read_plan(path)
    assert back == plan
    np.testing.assert_array_equal(back.segments.theta, plan.segments.theta)
    line = straight_line_plan(PAPER, (-1.0, 0.5), (1.0, 2.0))
    assert read_plan(write_plan(line, tmp_path / "l.json")) == line


def test_defaults_are_the_documented_ones() -> None:
    d = example_plan_dict()
    del d["goal_half_width"], d["uncertainty_radius"], d["waypoints"], d["method"], d["meta"]
    plan = plan_from_dict(d)
    assert plan.goal_half_width == 0.05 and plan.uncertainty_radius == 0.05
    d["goal_half_width"] = 0.1
    assert plan_from_dict(d).uncertainty_radius == 0.1


def _broken(edit) -> dict:
    d = example_plan_dict()
    edit(d)
    return d


CASES = [
    ("format missing", lambda d: d.pop("format"), "`format` is required"),
    ("format wrong", lambda d: d.update(format="convnav-plan/2"), "`format` must be exactly"),
    ("hill missing", lambda d: d.pop("hill"), "`hill` is required"),
    ("hill no kind", lambda d: d.update(hill={}), "`hill` must be an object with a `kind`"),
    ("start missing", lambda d: d.pop("start"), "`start` is required"),
    ("start short", lambda d: d.update(start=[1.0]), "`start` must be a point"),
    ("goal text", lambda d: d.update(goal=["a", 1]), "`goal` must be a point"),
    ("goal bool", lambda d: d.update(goal=[True, 1]), "`goal` must be a point"),
    ("segments missing", lambda d: d.pop("segments"), "`segments` is required"),
    ("segments list", lambda d: d.update(segments=[]), "`segments` must be an object"),
    ("segment field missing", lambda d: d["segments"].pop("alpha"), "`segments.alpha` is required"),
    ("segment extra", lambda d: d["segments"].update(speed=[1, 2]), "`segments.speed` is not"),
    ("segments empty", lambda d: d.update(
        segments={"theta": [], "p": [], "alpha": [], "duration": []}, waypoints=None),
     "at least one segment"),
    ("lengths differ", lambda d: d["segments"].update(p=[1.0]), "`segments.p` has length 1"),
    ("duration zero", lambda d: d["segments"].update(duration=[1.0, 0.0]),
     r"`segments.duration\[1\]` must be > 0"),
    ("alpha negative", lambda d: d["segments"].update(alpha=[-0.1, 0.1]),
     r"`segments.alpha\[0\]` must be >= 0"),
    ("theta not number", lambda d: d["segments"].update(theta=[0.1, "x"]),
     r"`segments.theta\[1\]` must be a number"),
    ("eta zero", lambda d: d.update(goal_half_width=0), "`goal_half_width` must be"),
    ("radius negative", lambda d: d.update(uncertainty_radius=-1), "`uncertainty_radius` must"),
    ("radius null", lambda d: d.update(uncertainty_radius=None), "`uncertainty_radius` must"),
    ("waypoints count", lambda d: d.update(waypoints=[[-1.5, 0.3], [0, 0]]),
     "K \\+ 1 = 3 points"),
    ("waypoints first", lambda d: d["waypoints"].__setitem__(0, [0.0, 0.0]),
     r"`waypoints\[0\]` must equal `start`"),
    ("waypoint bad", lambda d: d["waypoints"].__setitem__(1, [0.0]),
     r"`waypoints\[1\]` must be a point"),
    ("method number", lambda d: d.update(method=2), "`method` must be a string"),
    ("meta list", lambda d: d.update(meta=[]), "`meta` must be an object"),
    ("unknown field", lambda d: d.update(goal_half_widht=0.1), "`goal_half_widht` is not"),
]


@pytest.mark.parametrize(("name", "edit", "needle"), CASES, ids=[c[0] for c in CASES])
def test_each_broken_rule_names_its_field(name: str, edit, needle: str) -> None:
    d = _broken(edit)
    if d.get("waypoints", 0) is None:
        del d["waypoints"]
    with pytest.raises(PlanFormatError, match=needle):
        plan_from_dict(d)


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity"])
def test_nan_and_infinity_literals_are_refused(literal: str) -> None:
    text = json.dumps(example_plan_dict()).replace("0.31", literal)
    with pytest.raises(PlanFormatError, match=literal):
        parse_plan(text)


def test_non_finite_values_are_refused_when_built_in_code() -> None:
    with pytest.raises(PlanFormatError, match=r"`segments.theta\[0\]` must be finite"):
        Segments(theta=[np.nan], p=[1.0], alpha=[1.0], duration=[1.0])
    with pytest.raises(PlanFormatError, match="`start` must be finite"):
        Plan(hill={"kind": "paper"}, start=(np.inf, 0.0), goal=(0.0, 1.0),
             segments=Segments(theta=[0.0], p=[1.0], alpha=[1.0], duration=[1.0]))


def test_invalid_json_and_duplicates_and_non_object() -> None:
    with pytest.raises(PlanFormatError, match="not valid JSON"):
        parse_plan("{")
    with pytest.raises(PlanFormatError, match="appears twice"):
        parse_plan('{"format": "convnav-plan/1", "format": "convnav-plan/1"}')
    with pytest.raises(PlanFormatError, match="must be a JSON object"):
        parse_plan("[1, 2]")


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(PlanFormatError, match="plan file not found"):
        read_plan(tmp_path / "nope.json")


def test_unknown_hill_kind_is_refused_when_built() -> None:
    d = example_plan_dict()
    d["hill"] = {"kind": "volcano"}
    plan = plan_from_dict(d)
    with pytest.raises(PlanFormatError, match=r"`hill\.kind` must be one of"):
        plan.build_hill()


def test_start_or_goal_off_the_map_is_refused_when_built() -> None:
    d = example_plan_dict()
    d["goal"] = [1.2, 3.0]
    with pytest.raises(PlanFormatError, match=r"`goal` .* outside the hill's domain"):
        plan_from_dict(d).build_hill()


def test_grid_hill_path_resolves_beside_the_plan(tmp_path: Path) -> None:
    xs, ys = np.meshgrid(np.linspace(-2, 2, 41), np.linspace(0, 2.5, 26))
    np.save(tmp_path / "dem.npy", PAPER.height(np.stack([xs, ys], -1)))
    d = example_plan_dict()
    d["hill"] = {"kind": "grid", "path": "dem.npy", "x": [-2, 2], "y": [0, 2.5]}
    (tmp_path / "plan.json").write_text(json.dumps(d))
    hill = read_plan(tmp_path / "plan.json").build_hill()
    assert abs(float(hill.height([0.0, 1.0])) - float(PAPER.height([0.0, 1.0]))) < 1e-3


def test_write_is_atomic_and_leaves_no_temporary(tmp_path: Path) -> None:
    plan = plan_from_dict(example_plan_dict())
    target = tmp_path / "p.json"
    target.write_text("old")
    write_plan(plan, target)
    assert [p.name for p in tmp_path.iterdir()] == ["p.json"]
    assert read_plan(target) == plan


def test_goal_reached_is_the_closed_square() -> None:
    plan = plan_from_dict(example_plan_dict())
    assert plan.goal_reached([1.2499, 1.9501]) and not plan.goal_reached([1.2501, 2.0])
