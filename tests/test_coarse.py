"""T-OPT's grid on coarse rasters (``convnav.topt.coarse``): a pair whose straight line
spans more than SEGMENT_CELLS cells per segment of the default grid is solved on that grid
split k-fold, with the same horizon; a grid asked for is kept."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from convnav.cli import build_parser
from convnav.discretization import Discretization
from convnav.hill import hill_from_spec
from convnav.plancmd import topt_options
from convnav.topt import Topt
from convnav.topt.coarse import MAX_SPLIT, SEGMENT_CELLS, grid_split, split_grid
from convnav.topt.presets import TOPT_PRESETS
from tests.problems import write_small_dem


@pytest.fixture(scope="module")
def big(tmp_path_factory: pytest.TempPathFactory) -> object:
    """161 x 161 cells of 10 m: a plane with a ripple (the ground can be flat)."""
    folder = tmp_path_factory.mktemp("coarse")
    y, x = np.mgrid[0:161, 0:161] * 10.0
    np.save(folder / "big.npy", 0.15 * x + 0.1 * y + 8.0 * np.sin(x / 90.0))
    return hill_from_spec({"kind": "dem", "path": str(folder / "big.npy"), "cell_m": 10})


@pytest.mark.parametrize("spans, k", [(0.99, 1), (1.01, 2), (2.5, 3), (3.99, 4), (4.5, 4)])
def test_the_default_grid_is_split_by_the_cells_a_segment_spans(big: object, spans: float,
                                                                 k: int) -> None:
    """k is the smallest split that keeps the straight line within SEGMENT_CELLS cells per
    segment, at most MAX_SPLIT; the split grid has k times the segments, of dt / k."""
    preset = TOPT_PRESETS["m1"]
    assert preset.grid == Discretization() and MAX_SPLIT == 4
    span = spans * SEGMENT_CELLS * 10.0 * preset.grid.segments  # metres
    start = np.array([50.0, 50.0])
    goal = start + span * np.array([math.cos(0.6), math.sin(0.6)])
    assert grid_split(big, start, goal, preset) == k  # type: ignore[arg-type]
    split = split_grid(big, start, goal, preset)  # type: ignore[arg-type]
    assert split.grid.segments == k * preset.grid.segments
    assert split.grid.horizon == pytest.approx(preset.grid.horizon, rel=1e-12)
    assert split.segment_cells == 0.0  # splitting again changes nothing
    assert split_grid(big, start, goal, split) == split  # type: ignore[arg-type]
    assert replace(split, segment_cells=None, grid=preset.grid) == preset


def test_a_grid_asked_for_is_kept_and_smooth_hills_are_never_split(big: object) -> None:
    preset = TOPT_PRESETS["m2"]
    start, goal = (50.0, 50.0), (1500.0, 1200.0)  # 4.7 cells per segment of the default
    assert grid_split(big, start, goal, preset) == MAX_SPLIT  # type: ignore[arg-type]
    mine = replace(preset, grid=Discretization(30, 80.0))
    assert grid_split(big, start, goal, mine) == 1  # type: ignore[arg-type]
    # unless segment_cells says otherwise: 4.7 cells per 29 segments of 2 cells each
    assert grid_split(big, start, goal, replace(mine, segment_cells=2.0)) == 4  # type: ignore[arg-type]
    assert grid_split(big, start, goal, replace(preset, segment_cells=0.0)) == 1  # type: ignore[arg-type]
    paper = hill_from_spec({"kind": "paper"})
    assert grid_split(paper, (-1.5, 0.0), (1.5, 0.5), replace(preset, segment_cells=1e-6)) == 1
    # the command line's --n and --dt are a grid asked for
    parser = build_parser()
    for flags, n in (([], 50), (["--n", "50"], 50), (["--dt", "20"], 50)):
        args = parser.parse_args(["plan", "--method", "m2", "--start", "0", "0", "--goal",
                                  "1", "1", "--out", "x.json", *flags])
        options = topt_options(args)
        assert options.grid.n == n
        assert options.segment_cells == (None if not flags else 0.0)


def test_a_solve_runs_on_the_split_grid_and_its_plan_says_so(tmp_path: Path) -> None:
    """On the small DEM (2 m cells) with segment_cells 1, the pair's 17.7 cells over a
    5-segment grid split 4-fold: the plan has 20 segments of dt / 4, and its meta says so."""
    spec = write_small_dem(tmp_path)
    hill = hill_from_spec(json.loads(spec.read_text()), spec.parent)
    options = replace(TOPT_PRESETS["m1"], grid=Discretization(6, 200.0), segment_cells=1.0,
                      time_limit=30.0)
    start, goal = (40.0, 6.0), (30.0, 40.0)
    assert grid_split(hill, start, goal, options) == 4
    res = Topt(hill).solve(start, goal, options)
    assert res.plan is not None
    assert res.plan.meta["options"]["n"] == 21
    assert res.plan.meta["options"]["dt"] == pytest.approx(50.0, rel=1e-12)
    assert len(res.plan.segments.theta) == 20
    assert res.positions.shape == (21, 2)


def test_refinement_on_a_split_grid_keeps_the_default_grid_s_rk4_steps(big: object) -> None:
    """``rough.substep_cap``: 8 substeps on the default grid (and on shorter ones), 4 on
    twice its segments, none beyond 2 on three or four times; ``prepare`` builds those."""
    from convnav.topt.rough import MAX_RK4_SUBSTEPS, substep_cap
    from convnav.topt.warm import solve_shapes, with_slopes

    preset = TOPT_PRESETS["m8"]
    for n, cap in ((50, MAX_RK4_SUBSTEPS), (8, MAX_RK4_SUBSTEPS), (99, 4), (148, 2), (197, 2)):
        options = replace(preset, grid=Discretization(n, 10.0))
        assert substep_cap(options) == cap
        work = Topt(big).work  # type: ignore[arg-type]
        shapes = solve_shapes(work, with_slopes(work, options))
        assert max(o.rk4_substeps for o in shapes) == cap
    assert substep_cap(replace(preset, grid=Discretization(197, 10.0), rk4_substeps=3)) == 3


def test_an_experiment_worker_keeps_one_preset_s_problems(big: object, monkeypatch:
                                                          pytest.MonkeyPatch) -> None:
    """The experiment's worker drops the problems of another preset before building a new
    preset's (memory), and builds each (preset, grid) once."""
    from convnav.experiment import run

    built: list[tuple[str, int]] = []
    forgotten: list[int] = []

    class Stand:
        hill, work = big, big

        def prepare(self, options: object) -> float:
            built.append((options.mode.value, options.grid.n))  # type: ignore[attr-defined]
            return 1.0

        def forget(self) -> None:
            forgotten.append(len(built))

    monkeypatch.setattr(run, "_topt", lambda key: Stand())
    monkeypatch.setattr(run, "_PREPARED", set())
    near, far = ((50.0, 50.0), (300.0, 300.0)), ((50.0, 50.0), (900.0, 700.0))
    for preset, pair in (("m2", near), ("m2", far), ("m2", near), ("m8", far), ("m8", far),
                         ("m2", near)):
        run._prepare("big", preset, *pair)
    assert built == [("none", 50), ("none", 148), ("da", 148), ("none", 50)]
    assert forgotten == [2, 3]  # before m8 is built, and before m2 again
