"""The compiled spline evaluation (``convnav.cspline``): the numpy numbers (the table and the
simulator's right-hand side), its cache under the compile cache's trust rule (a named one, and
the default one in the user's cache folder), and the numpy path when it cannot be built."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from convnav.ccache import SPLINE_ENV, CacheTrustError, CodegenWarning, verified_library
from convnav.cli import main
from convnav.hill import hill_from_spec
from convnav.plan import Plan, Segments
from convnav.simulate import SimulationError, _segment_rhs, simulate
from convnav.spline import UniformSpline
from convnav.stops import GradientMemo, flat_event, leave_event, reach
from tests.problems import write_small_dem


def _heights(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:9, 0:12]
    return np.sin(0.7 * x) * np.cos(0.4 * y) + 0.05 * rng.standard_normal(x.shape)


@pytest.mark.parametrize("degree", [3, 5])
def test_the_compiled_table_is_the_numpy_table(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, degree: int) -> None:
    z = _heights(degree)
    monkeypatch.setenv(SPLINE_ENV, "off")
    reference = UniformSpline(z, -1.0, 0.3, 2.0, 0.45, degree=degree)
    assert reference._ctable is None
    monkeypatch.setenv(SPLINE_ENV, str(tmp_path / "cache"))
    fast = UniformSpline(z, -1.0, 0.3, 2.0, 0.45, degree=degree)
    assert fast._ctable is not None
    (library,) = (tmp_path / "cache").glob("spline-*.so")
    assert verified_library(library) is None
    rng = np.random.default_rng(1)
    # inside, on nodes, and beyond every edge (the edge pieces continue there)
    q = np.concatenate([rng.uniform([-2.0, 1.0], [3.0, 6.5], (200, 2)),
                        np.array([[-1.0, 2.0], [2.3, 5.6], [0.2, 3.35]])])
    for order in range(4):
        a, b = fast.table(q, order), reference.table(q, order)
        assert a.shape == b.shape == (q.shape[0], order + 1, order + 1)
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    grid = q[:24].reshape(4, 6, 2)  # any leading shape, and a non-contiguous view
    np.testing.assert_allclose(fast.table(grid, 2), reference.table(grid, 2), atol=1e-12)
    view = q[::2]
    np.testing.assert_allclose(fast.table(view, 1), reference.table(view, 1), atol=1e-12)
    # it pickles (for spawned workers and cluster nodes), and the copy compiles its own
    import pickle

    copy = pickle.loads(pickle.dumps(fast))
    assert copy._ctable is not None
    np.testing.assert_array_equal(copy.table(q, 2), fast.table(q, 2))
    # the evaluator's buffers are reused: a table handed out is not overwritten by the next
    # call with as many points, nor by one from another thread
    first = fast.table(q[:41], 2)
    fast.table(q[41:82], 2)
    np.testing.assert_allclose(first, reference.table(q[:41], 2), atol=1e-12)
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(4) as pool:
        tables = list(pool.map(lambda i: [fast.table(q[i:i + 41], 2) for _ in range(50)],
                               range(8)))
    for i, runs in enumerate(tables):
        for t in runs:
            np.testing.assert_allclose(t, reference.table(q[i:i + 41], 2), atol=1e-12)


def test_without_a_compiler_it_warns_and_uses_numpy(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CC", "no-such-compiler-convnav")
    monkeypatch.setenv(SPLINE_ENV, str(tmp_path / "nocc"))
    with pytest.warns(CodegenWarning, match="spline code generation: no C compiler"):
        s = UniformSpline(_heights(0), 0.0, 1.0, 0.0, 1.0)
    assert s._ctable is None
    assert np.isfinite(s.table(np.array([[3.0, 4.0]]), 2)).all()


def test_a_spline_cache_others_can_write_is_refused(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    monkeypatch.setenv(SPLINE_ENV, str(shared))
    with pytest.raises(CacheTrustError, match="writable by other users"):
        UniformSpline(_heights(0), 0.0, 1.0, 0.0, 1.0)
    argv = ["plan", "--method", "shortest", "--start", "-1.5", "0.3", "--goal", "-1.4", "0.4",
            "--out", str(tmp_path / "p.json")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert SPLINE_ENV in err and err.count("\n") == 1
    assert not (tmp_path / "p.json").exists() and list(shared.iterdir()) == []


def _small_dems(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> tuple[Any, Any]:
    """The small DEM (a saddle and a flat floor, tests/problems.py) evaluated by numpy and by
    the compiled loop."""
    spec_path = write_small_dem(tmp_path)
    spec = json.loads(spec_path.read_text())
    monkeypatch.setenv(SPLINE_ENV, "off")
    slow = hill_from_spec(spec, spec_path.parent)
    monkeypatch.setenv(SPLINE_ENV, str(tmp_path / "cache"))
    fast = hill_from_spec(spec, spec_path.parent)
    assert slow.spline._crhs is None and fast.spline._crhs is not None
    return slow, fast


def test_the_compiled_right_hand_side_is_the_numpy_one(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    slow, fast = _small_dems(tmp_path, monkeypatch)
    rng = np.random.default_rng(3)
    n = 9
    where = reach(slow)
    for theta, p, alpha in ((0.3, 1.0, 0.01), (2.5, 0.0, 0.02), (-1.0, 2.0, 1e-3),
                            (4.0, -0.5, 0.05)):
        pos = rng.uniform(-2.0, 50.0, (n + 1, 2))  # a few beyond the 48 m edge, too
        z = np.concatenate([pos.ravel(), rng.normal(size=4), [7.0, -1.0]])
        moving = rng.random(n + 1) > 0.3
        moving[0] = True
        memos = GradientMemo(), GradientMemo()
        a = _segment_rhs(slow, 2 * (n + 1), theta, p, alpha, moving, memos[0])(1.5, z)
        b = _segment_rhs(fast, 2 * (n + 1), theta, p, alpha, moving, memos[1])(1.5, z)
        assert not hasattr(a, "finite")
        np.testing.assert_allclose(b, a, rtol=1e-11, atol=1e-14)
        assert np.all(b[:2 * (n + 1)].reshape(-1, 2)[~moving] == 0.0)
        # the events read what the right-hand side kept, and it is what they compute
        slope = 0.05
        for memo in memos:
            for t, state, kept in ((1.5, z, True), (1.5, z + 1e-9, False), (1.6, z, False)):
                flat = flat_event(slow, 2 * (n + 1), slope, moving, memo)(t, state)
                leave = leave_event(where, 2 * (n + 1), moving, memo)(t, state)
                g = slow.gradient(state[:2 * (n + 1)].reshape(-1, 2)[moving])
                assert flat == pytest.approx(np.min(np.sum(g * g, -1)) - slope**2, rel=1e-10)
                q = state[:2 * (n + 1)].reshape(-1, 2)[moving]
                gap = np.min(np.minimum(np.minimum(q[:, 0] - where.x_min, where.x_max - q[:, 0]),
                                        np.minimum(q[:, 1] - where.y_min, where.y_max - q[:, 1])))
                assert leave == pytest.approx(gap, rel=1e-12)
                assert (memo.least_g2(t, state, moving) is not None) == kept


def test_simulations_with_the_compiled_right_hand_side_are_the_numpy_ones(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    slow, fast = _small_dems(tmp_path, monkeypatch)
    plans = [  # particles stop on the flat floor; particles stop at the map's east edge
        Plan(hill=slow.spec(), start=(16.0, 16.0), goal=(8.0, 8.0),
             segments=Segments(theta=[math.pi], p=[1.0], alpha=[0.01], duration=[700.0]),
             goal_half_width=4.0),
        Plan(hill=slow.spec(), start=(42.0, 20.0), goal=(44.0, 24.0),
             segments=Segments(theta=[-0.5, 0.3], p=[1.0, 0.5], alpha=[0.01, 0.01],
                               duration=[300.0, 100.0]), goal_half_width=4.0),
    ]
    reasons = []
    for plan in plans:
        a, b = simulate(plan, slow), simulate(plan, fast)
        assert a.n_evaluations == b.n_evaluations
        np.testing.assert_allclose(b.end, a.end, atol=1e-9)
        np.testing.assert_allclose(b.particle_ends, a.particle_ends, atol=1e-9)
        assert b.log_E_a == pytest.approx(a.log_E_a, abs=1e-9)
        assert b.linearized.log_E_a == pytest.approx(a.linearized.log_E_a, abs=1e-9)
        assert [(s.particle, s.reason) for s in b.stalled] == [
            (s.particle, s.reason) for s in a.stalled]
        for sa, sb in zip(a.stalled, b.stalled, strict=True):
            assert sb.time == pytest.approx(sa.time, abs=1e-6)
        reasons += [s.reason for s in a.stalled]
    assert {"flat", "off_map"} <= set(reasons)
    # a velocity that overflows (|grad h|^-p, p = 2000) is one line on both paths
    steep = Plan(hill=slow.spec(), start=(36.0, 20.0), goal=(44.0, 24.0),
                 segments=Segments(theta=[0.3], p=[2000.0], alpha=[0.01], duration=[10.0]),
                 goal_half_width=4.0)
    for hill in (slow, fast):
        with pytest.raises(SimulationError, match="velocity is not finite at t = 0 s"):
            simulate(steep, hill)


def test_the_spline_is_compiled_by_default_into_the_user_s_cache(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(SPLINE_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s = UniformSpline(_heights(0), 0.0, 1.0, 0.0, 1.0)
    assert s._ctable is not None and s._crhs is not None
    folder = tmp_path / "xdg" / "convnav"
    (library,) = folder.glob("spline-*.so")
    assert verified_library(library) is None and (folder.stat().st_mode & 0o777) == 0o700
    # "off" is numpy; so is the default without a compiler, quietly
    monkeypatch.setenv(SPLINE_ENV, "off")
    assert UniformSpline(_heights(0), 0.0, 1.0, 0.0, 1.0)._ctable is None
    monkeypatch.delenv(SPLINE_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "other"))
    monkeypatch.setenv("CC", "no-such-compiler-convnav")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert UniformSpline(_heights(0), 0.0, 1.0, 0.0, 1.0)._ctable is None
    assert not (tmp_path / "other").exists()
    # a default folder someone else could write is never loaded from, and says so
    monkeypatch.delenv("CC")
    shared = tmp_path / "shared" / "convnav"
    shared.mkdir(parents=True)
    shared.chmod(0o777)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "shared"))
    with pytest.warns(CodegenWarning, match="writable by other users"):
        assert UniformSpline(_heights(0), 0.0, 1.0, 0.0, 1.0)._ctable is None
    assert list(shared.iterdir()) == []
