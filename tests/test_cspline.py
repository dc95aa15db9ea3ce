"""The opt-in compiled spline evaluation (``convnav.cspline``): the numpy numbers, its cache
under the compile cache's trust rule, and the numpy path when it cannot be built."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from convnav.ccache import SPLINE_ENV, CacheTrustError, CodegenWarning, verified_library
from convnav.cli import main
from convnav.spline import UniformSpline


def _heights(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:9, 0:12]
    return np.sin(0.7 * x) * np.cos(0.4 * y) + 0.05 * rng.standard_normal(x.shape)


@pytest.mark.parametrize("degree", [3, 5])
def test_the_compiled_table_is_the_numpy_table(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, degree: int) -> None:
    z = _heights(degree)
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
