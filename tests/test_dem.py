"""DEMs as hills: reading and checking, flat ground, the planners, the simulator, the
certificate and physics on a small DEM with a saddle and a flat floor (tests/problems.py)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from convnav.cli import main
from convnav.contraction import curvature_cells
from convnav.dem import heights_digest, jacksboro_spec
from convnav.errors import HillError, InvalidParameterError
from convnav.flat import min_slope, planning_slope
from convnav.hill import hill_from_spec
from convnav.methods import plan_method
from convnav.plan import Plan, Segments
from convnav.planfile import read_plan
from convnav.planners.bias import bias_scale
from convnav.raster import MAX_DEM_CELLS
from convnav.scale import default_goal_half_width, plan_scale, working_hill
from convnav.simulate import SimulationError, simulate
from tests.problems import small_dem_heights, write_small_dem


@pytest.fixture(scope="module")
def dem(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object]:
    spec = write_small_dem(tmp_path_factory.mktemp("dem"))
    return spec, hill_from_spec(json.loads(spec.read_text()), spec.parent)


def test_a_dem_is_in_metres_with_its_own_slopes(dem: tuple[Path, object]) -> None:
    _, hill = dem
    d = hill.domain  # type: ignore[attr-defined]
    assert (d.x_min, d.x_max, d.y_min, d.y_max) == (0.0, 48.0, 0.0, 48.0)
    # first row north: the file's last row is the south edge, y = 0
    z = small_dem_heights()
    np.testing.assert_allclose(hill.height(np.array([[0.0, 0.0], [48.0, 48.0]])),  # type: ignore[attr-defined]
                               [z[-1, 0], z[0, -1]], atol=1e-9)
    # far from the saddle and the floor the slope is the plane's: atan(0.18) east
    g = hill.gradient(np.array([40.0, 10.0]))  # type: ignore[attr-defined]
    assert math.degrees(math.atan(g[0])) == pytest.approx(10.2, abs=0.3)
    assert plan_scale(hill) == pytest.approx(48 / 2.5)  # type: ignore[arg-type]
    assert default_goal_half_width(hill) == pytest.approx(0.96)  # type: ignore[arg-type]
    spec = hill.spec()  # type: ignore[attr-defined]
    assert spec["sha256"] == heights_digest(hill.heights) and Path(spec["path"]).is_absolute()  # type: ignore[attr-defined]


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"cell_m": 0}, "hill.cell_m"),
        ({"cell_m": [2, "x"]}, "hill.cell_m"),
        ({"crop": [0, 30, 0, 10]}, "hill.crop"),
        ({"crop": [5, 5, 0, 10]}, "hill.crop"),
        ({"first_row": "west"}, "hill.first_row"),
        ({"colour": 1}, "hill.colour"),
        ({"z_unit_m": -1}, "hill.z_unit_m"),
        ({"sha256": "0" * 64}, "hill.sha256"),
        ({"max_slope_deg": 0.5}, "hill.max_slope_deg"),
        ({"array": "elevation"}, "hill.array"),
        ({"degree": 4}, "hill.degree"),
    ],
)
def test_bad_dem_specs_name_the_field(dem: tuple[Path, object], change: dict,
                                      needle: str) -> None:
    spec_path, _ = dem
    spec = {**json.loads(spec_path.read_text()), **change}
    with pytest.raises(HillError, match=needle.replace(".", r"\.")):
        hill_from_spec(spec, spec_path.parent)


def test_a_huge_npy_header_is_refused_before_its_data_is_read(tmp_path: Path) -> None:
    from numpy.lib import format as npformat

    with open(tmp_path / "huge.npy", "wb") as fh:  # a header claiming 10^6 x 10^6, no data
        npformat.write_array_header_1_0(fh, {"descr": "<f8", "fortran_order": False,
                                             "shape": (10**6, 10**6)})
    spec = {"kind": "dem", "path": str(tmp_path / "huge.npy"), "cell_m": 1}
    with pytest.raises(HillError, match=f"more than the {MAX_DEM_CELLS}"):
        hill_from_spec(spec)
    with pytest.raises(HillError, match="more than the"):
        hill_from_spec({"kind": "grid", "path": str(tmp_path / "huge.npy"), "x": [0, 1],
                        "y": [0, 1]})
    short = tmp_path / "short.npy"
    short.write_bytes((tmp_path / "huge.npy").read_bytes()[:128])
    np.save(tmp_path / "ok.npy", small_dem_heights())
    (tmp_path / "short.npy").write_bytes((tmp_path / "ok.npy").read_bytes()[:-100])
    with pytest.raises(HillError, match="truncated"):
        hill_from_spec({"kind": "dem", "path": str(short), "cell_m": 2})


def test_npz_geotiff_crop_resample_and_the_shipped_sample(tmp_path: Path) -> None:
    z = small_dem_heights()
    np.savez(tmp_path / "d.npz", elevation=z, other=z * 2)
    a = hill_from_spec({"kind": "dem", "path": str(tmp_path / "d.npz"), "cell_m": 2})
    b = hill_from_spec({"kind": "dem", "path": str(tmp_path / "d.npz"), "array": "other",
                        "cell_m": 2})
    q = np.array([[10.0, 30.0]])
    assert b.height(q)[0] == pytest.approx(2 * a.height(q)[0])
    tifffile = pytest.importorskip("tifffile")
    tifffile.imwrite(tmp_path / "d.tif", z.astype(np.float32))
    t = hill_from_spec({"kind": "dem", "path": str(tmp_path / "d.tif"), "cell_m": 2})
    np.testing.assert_allclose(t.height(q), a.height(q), atol=1e-4)
    crop = hill_from_spec({"kind": "dem", "path": str(tmp_path / "d.npz"), "cell_m": 2,
                           "crop": [5, 25, 3, 20]})
    # rows 5..24 as stored (north first): the crop's south-west node is stored row 24, col 3
    assert crop.shape == (20, 17) and crop.height(np.zeros((1, 2)))[0] == pytest.approx(z[24, 3])
    coarse = hill_from_spec({"kind": "dem", "path": str(tmp_path / "d.npz"), "cell_m": 2,
                             "resample_m": 4})
    assert coarse.shape == (13, 13) and coarse.domain.x_max == pytest.approx(48.0)
    sample = hill_from_spec(jacksboro_spec([20, 71, 220, 271]))
    assert sample.shape == (51, 51) and sample.domain.x_max == pytest.approx(50 * 74.48)


def test_cells_without_data_are_refused_with_where_they_are(tmp_path: Path) -> None:
    z = small_dem_heights()
    void = z.copy()
    void[3:5, 7] = -32768.0  # an SRTM void
    np.save(tmp_path / "v.npy", void)
    spec = {"kind": "dem", "path": str(tmp_path / "v.npy"), "cell_m": 2}
    with pytest.raises(HillError, match=r"2 cells hold -32768, a usual no-data marker .*"
                                        r"rows 3-4, columns 7-7 as stored"):
        hill_from_spec(spec)
    with pytest.raises(HillError, match=r"2 cells have no data, within rows 3-4"):
        hill_from_spec({**spec, "nodata": -32768})
    # null: the user says they are heights; a crop without them is a hill
    assert hill_from_spec({**spec, "nodata": None}).shape == z.shape
    assert hill_from_spec({**spec, "crop": [5, 25, 0, 25]}).shape == (20, 25)
    with pytest.raises(HillError, match=r"1 cell has no data, within rows 4-4, columns 7-7"):
        hill_from_spec({**spec, "nodata": -32768, "crop": [4, 25, 0, 25]})
    nan = z.copy()
    nan[10, 2] = np.nan
    np.save(tmp_path / "n.npy", nan)
    with pytest.raises(HillError, match=r"1 cell has no data, within rows 10-10, columns 2-2"):
        hill_from_spec({"kind": "dem", "path": str(tmp_path / "n.npy"), "cell_m": 2})
    with pytest.raises(HillError, match=r"`hill.nodata` must be a finite number"):
        hill_from_spec({**spec, "nodata": "-32768"})
    tifffile = pytest.importorskip("tifffile")
    tagged = z.astype(np.float32)
    tagged[0, 0] = -500.0  # a GeoTIFF's own marker, from its GDAL_NODATA tag
    tifffile.imwrite(tmp_path / "t.tif", tagged, extratags=[(42113, "s", 0, "-500", True)])
    tif = {"kind": "dem", "path": str(tmp_path / "t.tif"), "cell_m": 2}
    with pytest.raises(HillError, match=r"1 cell has no data, within rows 0-0, columns 0-0"):
        hill_from_spec(tif)
    assert hill_from_spec({**tif, "nodata": None}).shape == z.shape
    # GDAL writes float32's lowest to 15 digits: it still marks the cells that hold it
    tagged[0, 0] = np.finfo(np.float32).min
    tifffile.imwrite(tmp_path / "t.tif", tagged,
                     extratags=[(42113, "s", 0, "-3.40282346638529e+38", True)])
    with pytest.raises(HillError, match=r"1 cell has no data, within rows 0-0, columns 0-0"):
        hill_from_spec(tif)


def test_flat_ground_stops_particles_and_names_the_point_for_the_nominal(
        dem: tuple[Path, object]) -> None:
    _, hill = dem
    floor = np.array([8.0, 8.0])
    assert np.linalg.norm(hill.gradient(floor)) < min_slope(hill)  # type: ignore[attr-defined, arg-type]
    # straight downhill (theta = pi, p = 1) from above the basin: the nominal robot reaches
    # its floor, and the simulation ends with an error naming the point
    into = Plan(hill=hill.spec(), start=(16.0, 12.0), goal=(8.0, 8.0),  # type: ignore[attr-defined]
                segments=Segments(theta=[math.pi], p=[1.0], alpha=[0.01], duration=[3000.0]),
                goal_half_width=1.0, base_dir=None)
    with pytest.raises(SimulationError, match=r"nominal robot reaches flat ground at \("):
        simulate(into, hill)  # type: ignore[arg-type]
    # the same heading for 700 s from farther up: the nominal stops short of the floor, the
    # particles on the south-west side of its circle (r = 4 m) reach it, stop and are listed
    short = Plan(hill=hill.spec(), start=(16.0, 16.0), goal=(8.0, 8.0),  # type: ignore[attr-defined]
                 segments=Segments(theta=[math.pi], p=[1.0], alpha=[0.01], duration=[700.0]),
                 goal_half_width=4.0)
    res = simulate(short, hill)  # type: ignore[arg-type]
    assert sorted(s.particle for s in res.stalled) == [24, 25, 26, 27, 28]
    for st in res.stalled:
        assert st.reason == "flat" and 0 < st.time < 700
        g = np.linalg.norm(hill.gradient(np.array(st.point)))  # type: ignore[attr-defined]
        assert g == pytest.approx(min_slope(hill), rel=1e-3)  # type: ignore[arg-type]
        # a stopped particle stays where it stopped
        np.testing.assert_allclose(res.particle_ends[st.particle - 1], st.point, atol=1e-9)


def test_the_plan_command_retries_a_failed_topt_solve_from_b_rrt(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """On a tilted plane D_a is 0 everywhere (H = 0), so m8's solve fails; ``convnav plan``
    then retries from a B-RRT plan, as the experiment does, and reports both in one JSON
    object with exit 1 (it raised a TypeError before: ``init`` passed twice)."""
    y, x = np.mgrid[0:12, 0:12] * 30.0
    np.save(tmp_path / "plane.npy", 0.2 * x + 0.1 * y)
    spec = tmp_path / "plane.json"
    spec.write_text(json.dumps({"kind": "dem", "path": str(tmp_path / "plane.npy"),
                                "cell_m": 30}))
    out = tmp_path / "p.json"
    rc = main(["plan", "--method", "m8", "--hill", str(spec), "--start", "60", "60",
               "--goal", "250", "200", "--n", "6", "--out", str(out), "--json"])
    report = json.loads(capsys.readouterr().out)
    assert rc == 1 and not out.exists()
    assert report["feasible"] is False and report["first_status"] == report["status"]
    assert report["fallback"] == "b-rrt" and report["rrt_found"] is True


def test_a_start_on_flat_ground_is_refused_by_every_planner(
        dem: tuple[Path, object], capsys: pytest.CaptureFixture[str]) -> None:
    """The basin floor at (8, 8) is flat: the controller is undefined there, so every
    planner refuses it at once, in one line naming the start (before: T-OPT and B-RRT spent
    their 30 s limits, T-OPT on NaN)."""
    path, hill = dem
    for method in ("m1", "m3", "m8", "straight"):
        with pytest.raises(InvalidParameterError, match=r"`start` \[8.0, 8.0\] lies on flat "
                                                        r"ground \(slope 0.\d+ deg, under "
                                                        r"the hill's 1 deg"):
            plan_method(method, hill, (8.0, 8.0), (30.0, 40.0))  # type: ignore[arg-type]
    rc = main(["plan", "--method", "m3", "--hill", str(path), "--start", "8", "8", "--goal",
               "30", "40", "--out", str(path.parent / "never.json")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "--start [8.0, 8.0] lies on flat" in err
    assert not (path.parent / "never.json").exists()


def test_rrt_actions_are_at_most_a_cell_long_on_a_large_dem(tmp_path: Path) -> None:
    """On a DEM whose map unit spans many cells the presets' action (0.025 map units) is cut
    to one cell (``MAX_ACTION_CELLS``), so that the checks at each action's midpoint and
    end fall within half a cell; on the small DEM (0.25 cells) it is the preset's."""
    from convnav.planners.presets import RRT_PRESETS
    from convnav.planners.search import MAX_ACTION_CELLS, plan_rrt, within_cells

    y, x = np.mgrid[0:161, 0:161] * 10.0
    np.save(tmp_path / "big.npy", 0.15 * x + 0.1 * y + 8.0 * np.sin(x / 90.0))
    hill = hill_from_spec({"kind": "dem", "path": str(tmp_path / "big.npy"), "cell_m": 10})
    s = plan_scale(hill)  # 640 m a map unit: the preset's action is 16 m, 1.6 cells
    preset = RRT_PRESETS["m3"]
    assert preset.action_size * s > 10.0 * MAX_ACTION_CELLS
    cap = 10.0 * MAX_ACTION_CELLS / s
    assert MAX_ACTION_CELLS == 1.0
    assert within_cells(hill, preset, s).action_size == pytest.approx(cap, rel=1e-12)
    res = plan_rrt(hill, (300.0, 300.0), (600.0, 500.0), preset, seed=0, method="m3")
    assert res.found and res.plan is not None
    assert res.plan.meta["action_size"] == pytest.approx(cap, rel=1e-12)
    small = hill_from_spec(json.loads(write_small_dem(tmp_path).read_text()), tmp_path)
    assert within_cells(small, preset, plan_scale(small)) == preset


def test_a_b_rrt_path_the_executed_robot_leaves_is_re_aimed_through_its_nodes(
        dem: tuple[Path, object]) -> None:
    """A found path whose executed robot misses the goal (here: headings put 0.1 rad off,
    as the tree's two RK4 steps per action can on a coarse DEM) is re-aimed on the
    accurate integrator through the tree's nodes and found, where the search has no
    contraction constraint; without re-aiming it is rejected."""
    from dataclasses import replace

    from convnav.planners.executed import executed_check
    from convnav.planners.presets import RRT_PRESETS
    from convnav.planners.search import plan_rrt

    _, hill = dem
    res = plan_rrt(hill, (40.0, 6.0), (30.0, 40.0), RRT_PRESETS["m3"], seed=1,  # type: ignore[arg-type]
                   method="m3")
    assert res.found and res.plan is not None
    seg = res.plan.segments
    off = replace(res.plan, segments=replace(seg, theta=np.asarray(seg.theta) + 0.1))
    assert not simulate(off, hill, particles=3).goal_reached  # type: ignore[arg-type]
    bad = replace(res, plan=off, solve_time_s=0.0)
    rejected = executed_check(hill, bad, 60.0)  # type: ignore[arg-type]
    assert not rejected.found and rejected.rejected_plan is off
    fixed = executed_check(hill, bad, 60.0, reaim=True)  # type: ignore[arg-type]
    assert fixed.found and fixed.plan is not None and fixed.plan.meta["reaimed"]["followed"]
    assert simulate(fixed.plan, hill, particles=3).goal_reached  # type: ignore[arg-type]
    assert np.max(np.abs(np.asarray(fixed.plan.segments.theta) - seg.theta)) < 0.2


def test_planners_keep_off_flat_ground_and_reach_the_goal(dem: tuple[Path, object]) -> None:
    _, hill = dem
    start, goal = (40.0, 6.0), (30.0, 40.0)
    for name in ("m3", "shortest"):
        out = plan_method("straight" if name == "shortest" else name, hill, start, goal,
                          seed=1)  # type: ignore[arg-type]
        assert out.success and out.plan is not None, out.status
        res = simulate(out.plan, hill)  # type: ignore[arg-type]
        assert res.goal_reached
        wp = out.plan.waypoints
        assert wp is not None
        if name == "m3":  # every tree node keeps 3x off the flat threshold
            g = np.linalg.norm(hill.gradient(wp), axis=-1)  # type: ignore[attr-defined]
            assert g.min() >= planning_slope(hill) * 0.999  # type: ignore[arg-type]
            # the paper's b, applied at this terrain's scale (convnav.planners.bias)
            scale = bias_scale(working_hill(hill)[0])  # type: ignore[arg-type]
            assert out.plan.meta["bias"] == 1.5 and abs(scale - 1.0) > 0.5
            assert out.plan.meta["bias_scale"] == pytest.approx(scale, rel=1e-12)
    # the m5 certificate on the DEM: the saddle region (K < 0) against the plane (K ~ 0)
    cells = curvature_cells(hill)  # type: ignore[arg-type]
    assert cells.n_cells >= 2


def test_the_dem_through_the_command_line_and_a_short_rollout(
        dem: tuple[Path, object], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from tests.problems import FAST_FLAGS

    spec, _ = dem
    out = tmp_path / "p.json"
    argv = ["plan", "--method", "shortest", "--hill", str(spec), "--start", "20", "14",
            "--goal", "36", "22", "--out", str(out)]
    assert main(argv) == 0
    capsys.readouterr()
    plan = read_plan(out)
    assert plan.hill["kind"] == "dem" and plan.goal_half_width == pytest.approx(0.96)
    moved = tmp_path / "elsewhere"
    moved.mkdir()
    (moved / "p.json").write_text(out.read_text())  # the plan stays valid wherever it goes
    assert main(["simulate", str(moved / "p.json"), "--json"]) == 0
    sim = json.loads(capsys.readouterr().out)
    assert sim["goal_reached"] and sim["traversable"] and sim["path_max_slope_deg"] < 20
    from validation.cli import main as vmain

    assert vmain(["compare", str(out), "--particles", "4", *FAST_FLAGS, "--json"]) == 0
    cmp = json.loads(capsys.readouterr().out)
    # physics follows: the nominal ends within 2% of the 17.9 m path of the kinematic end
    assert cmp["nominal_followed"] and cmp["nominal_end_difference"] < 0.36
    assert abs(cmp["delta_log_E_a"]) < 0.15 and cmp["verdict"] in ("agrees", "disagrees")
    assert cmp["resolution"]["log_E_a"] is None  # no floor calibrated for this DEM
    assert "no calibration for this configuration" in cmp["resolution"]["source"]


def test_the_experiment_and_its_figures_on_a_dem(dem: tuple[Path, object], tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    spec, _ = dem
    out = tmp_path / "exp"
    assert main(["experiment", "--hill", str(spec), "--trials", "2", "--methods", "m1,m3",
                 "--no-extras", "--out", str(out)]) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["hill"]["kind"] == "dem"
    # T-OPT's refinement shapes are built before m1's first trial, outside its time
    rows = [json.loads((out / f"rows/m1/{t:04d}.json").read_text()) for t in (0, 1)]
    assert rows[0]["setup_s"] > 0.0 and "setup_s" not in rows[1]
    figures = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert "fig2_map.png" in figures and "log_ea_distribution.png" in figures
    assert "m1" in (out / "table1.md").read_text()


def test_experiment_pairs_are_joined_by_drivable_ground(tmp_path: Path) -> None:
    """A level terrace across the map (no slope to follow) splits it in a west and an east
    slope: no pair joins them, and the lattice's connected parts answer as its search does."""
    from convnav.cellpath import TraversableGround
    from convnav.scale import working_hill
    from convnav.trials import terrain_pairs

    y, x = np.mgrid[0:40, 0:40] * 2.0
    h = np.where(x < 30.0, 0.25 * x, np.where(x > 48.0, 0.25 * (x - 18.0), 7.5)) + 0.05 * y
    np.save(tmp_path / "terrace.npy", h[::-1])
    hill = hill_from_spec({"kind": "dem", "path": "terrace.npy", "cell_m": 2.0}, tmp_path)
    pairs = terrain_pairs(hill, 30, seed=1)
    west = pairs[..., 0] < 39.0
    assert np.all(west[:, 0] == west[:, 1])  # never across the terrace
    assert 0 < int(np.sum(west[:, 0])) < 30  # both sides are drawn
    work, s = working_hill(hill)
    ground = TraversableGround(work, planning_slope(work), np.inf)
    rng = np.random.default_rng(0)
    for a, b in rng.uniform([2.0, 2.0], [76.0, 76.0], (40, 2, 2)) / s:
        assert ground.connects(a, b) == (ground.path(a, b) is not None)


def test_the_experiment_draws_its_pairs_at_the_distance_it_is_given(
        dem: tuple[Path, object], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``convnav experiment --distance LOW HIGH`` draws terrain pairs that far apart
    (fractions of the map's smaller side) and records the range in config.json; a range
    for the paper hill, or an inverted one, is one line with exit 2 and no folder."""
    from convnav.experiment import ExperimentConfig
    from convnav.experiment.run import experiment_units

    path, hill = dem
    side = 48.0  # the small DEM's 25 x 25 nodes of 2 m
    for rng in ((0.1, 0.2), (0.6, 0.9)):
        cfg = ExperimentConfig(trials=8, seed=2, methods=("m3",), extras=False,
                               hill=hill.spec(), distance=rng)  # type: ignore[attr-defined]
        gap = [np.hypot(*np.subtract(u.goal, u.start)) / side for u in experiment_units(cfg)]
        assert len(gap) == 8 and rng[0] <= min(gap) and max(gap) <= rng[1]
        assert cfg.to_json()["distance"] == list(rng)
    assert "distance" not in ExperimentConfig(trials=2, hill=hill.spec()).to_json()  # type: ignore[attr-defined]
    for args, why in ((["--distance", "0.2", "0.1", "--hill", str(path)], "low < high"),
                      (["--distance", "0.1", "0.2"], "on a paper hill")):
        rc = main(["experiment", "--trials", "2", "--methods", "m3", *args, "--out",
                   str(tmp_path / "never")])
        err = capsys.readouterr().err
        assert rc == 2 and err.count("\n") == 1 and why in err
        assert not (tmp_path / "never").exists()


def test_a_band_of_flat_ground_thinner_than_the_lattice_is_not_jumped(tmp_path: Path) -> None:
    """A one-cell level terrace across a slope: the ground the planners may drive ends at it
    on both sides, so nothing joins west and east, whether the lattice's moves or a point's
    join to the nodes within 3 spacings (which, before, reached across a band thinner than
    that: the 180 m crop's pair 25 had no path a planner could drive)."""
    from convnav.cellpath import TraversableGround
    from convnav.scale import working_hill

    y, x = np.mgrid[0:40, 0:40] * 2.0
    h = np.where(x <= 30.0, 0.25 * x, 0.25 * (x - 2.0)) + 0.01 * y
    np.save(tmp_path / "step.npy", h[::-1])
    hill = hill_from_spec({"kind": "dem", "path": "step.npy", "cell_m": 2.0}, tmp_path)
    work, s = working_hill(hill)
    floor = planning_slope(work)
    row = np.stack([np.linspace(20.0, 40.0, 2001), np.full(2001, 40.0)], -1) / s
    flat = row[np.linalg.norm(work.gradient(row), axis=-1) < floor]  # type: ignore[attr-defined]
    assert flat.size and np.ptp(flat[:, 0]) * s < 3.0  # the band: under 3 m wide
    ground = TraversableGround(work, floor, np.inf)
    east = np.array([60.0, 40.0]) / s
    for start_x in (flat[0, 0] * s - 0.5, 10.0):  # at the band's edge, and far from it
        start = np.array([start_x, 40.0]) / s
        assert not ground.connects(start, east) and ground.path(start, east) is None
    assert ground.connects(np.array([5.0, 10.0]) / s, np.array([15.0, 60.0]) / s)
