"""Hills: analytic derivatives against central differences; the grid hill against the
analytic one; curvature (eq. 16)."""

from __future__ import annotations

import numpy as np
import pytest

from convnav.errors import HillError
from convnav.grid_hill import GridHill
from convnav.hill import (
    Domain,
    PaperHill,
    curvature_sign,
    gaussian_curvature,
    hill_from_spec,
)
from tests.problems import PAPER


def _central(fun, q: np.ndarray, k: int, h: float) -> np.ndarray:
    e = np.zeros(2)
    e[k] = h
    return (fun(q + e) - fun(q - e)) / (2 * h)


def test_paper_hill_derivatives_match_central_differences() -> None:
    rng = np.random.default_rng(0)
    q = PAPER.domain.sample(rng, 500)
    h = 1e-5  # truncation ~ h^2 |h'''| ~ 1e-10 * 30; round-off ~ 1e-16 * 30 / h ~ 3e-10
    for k in range(2):
        np.testing.assert_allclose(
            _central(PAPER.height, q, k, h), PAPER.gradient(q)[:, k], atol=1e-8
        )
        np.testing.assert_allclose(
            _central(PAPER.gradient, q, k, h), PAPER.hessian(q)[:, :, k], atol=1e-8
        )
        np.testing.assert_allclose(
            _central(PAPER.hessian, q, k, h), PAPER.third_derivatives(q)[..., k], atol=1e-7
        )


def test_paper_hill_formula_and_shapes() -> None:
    q = np.array([[0.3, 1.1], [-1.0, 2.0]])
    np.testing.assert_allclose(PAPER.height(q), 3 * q[:, 1] + np.sin(q[:, 0] + q[:, 0] * q[:, 1]))
    assert PAPER.gradient(q.reshape(1, 2, 2)).shape == (1, 2, 2)
    assert PAPER.hessian(q[0]).shape == (2, 2)
    t = PAPER.third_derivatives(q)
    assert t.shape == (2, 2, 2, 2)
    np.testing.assert_array_equal(t, np.transpose(t, (0, 2, 1, 3)))
    np.testing.assert_array_equal(t, np.transpose(t, (0, 3, 2, 1)))


def test_paper_gradient_never_vanishes_on_domain() -> None:
    xs, ys = np.meshgrid(np.linspace(-2, 2, 201), np.linspace(0, 2.5, 201))
    g = PAPER.gradient(np.stack([xs, ys], -1))
    assert np.min(np.linalg.norm(g, axis=-1)) >= 1.0


def _paper_grid(spacing: float) -> GridHill:
    d = PAPER.domain
    nx = round((d.x_max - d.x_min) / spacing) + 1
    ny = round((d.y_max - d.y_min) / spacing) + 1
    xs, ys = np.meshgrid(np.linspace(d.x_min, d.x_max, nx), np.linspace(d.y_min, d.y_max, ny))
    return GridHill(PAPER.height(np.stack([xs, ys], -1)), (d.x_min, d.x_max), (d.y_min, d.y_max))


@pytest.mark.parametrize(
    ("spacing", "tol_h", "tol_g", "tol_hess"),
    [
        # Quintic interpolation: errors scale like s^6, s^5, s^4 times the hill's 6th, 5th
        # and 4th derivatives (which grow like (1 + y)^6, ~1.8e3 at the top edge). Measured
        # worst errors over the interior (0.1 from the edge), 2000 points: s = 0.05 gives
        # 7.7e-9, 4.2e-7, 4.1e-5; s = 0.025 gives 2.6e-11, 2.8e-9, 7.7e-7. Each tolerance is
        # about 3x the measured worst case.
        (0.05, 2.5e-8, 1.3e-6, 1.3e-4),
        (0.025, 8e-11, 9e-9, 2.5e-6),
    ],
)
def test_grid_hill_approximates_paper_hill(
    spacing: float, tol_h: float, tol_g: float, tol_hess: float
) -> None:
    grid = _paper_grid(spacing)
    rng = np.random.default_rng(1)
    q = np.stack([rng.uniform(-1.9, 1.9, 2000), rng.uniform(0.1, 2.4, 2000)], -1)
    assert np.max(np.abs(grid.height(q) - PAPER.height(q))) < tol_h
    assert np.max(np.abs(grid.gradient(q) - PAPER.gradient(q))) < tol_g
    assert np.max(np.abs(grid.hessian(q) - PAPER.hessian(q))) < tol_hess


def test_grid_hill_third_derivatives_are_its_hessians_slope() -> None:
    grid = _paper_grid(0.05)
    rng = np.random.default_rng(2)
    q = np.stack([rng.uniform(-1.9, 1.9, 200), rng.uniform(0.1, 2.4, 200)], -1)
    for k in range(2):
        np.testing.assert_allclose(
            _central(grid.hessian, q, k, 1e-5), grid.third_derivatives(q)[..., k], atol=1e-4
        )


def test_grid_hill_from_npy_spec_round_trip(tmp_path) -> None:
    grid = _paper_grid(0.1)
    np.save(tmp_path / "dem.npy", grid.heights)
    spec = {"kind": "grid", "path": "dem.npy", "x": [-2.0, 2.0], "y": [0.0, 2.5]}
    hill = hill_from_spec(spec, base_dir=tmp_path)
    q = np.array([[0.1, 1.2], [-1.3, 0.4]])
    np.testing.assert_allclose(hill.height(q), grid.height(q), atol=1e-12)
    # the plan's copy names the file absolutely, with the heights' digest
    written = hill.spec()
    assert written["path"] == str(tmp_path / "dem.npy") and len(written["sha256"]) == 64
    assert {k: v for k, v in written.items() if k not in ("path", "sha256")} == {
        k: v for k, v in spec.items() if k != "path"}
    elsewhere = hill_from_spec(written, base_dir=tmp_path / "another" / "folder")
    np.testing.assert_allclose(elsewhere.height(q), grid.height(q), atol=1e-12)
    np.save(tmp_path / "dem.npy", grid.heights + 1.0)  # the file changed since
    with pytest.raises(HillError, match=r"hill\.sha256"):
        hill_from_spec(written)
    inline = hill_from_spec(grid.spec())
    np.testing.assert_allclose(inline.gradient(q), grid.gradient(q), atol=1e-12)


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        ({"kind": "mountain"}, "hill.kind"),
        ({"kind": "paper", "scale": 2}, "hill.scale"),
        ({"kind": "grid", "x": [0, 1], "y": [0, 1]}, "exactly one of"),
        ({"kind": "grid", "heights": [[0.0] * 8] * 8, "x": [1, 0], "y": [0, 1]}, "hill.x"),
        ({"kind": "grid", "heights": [[0.0] * 8] * 8, "x": [0, 1], "y": [0]}, "hill.y"),
        ({"kind": "grid", "heights": [[0.0] * 3] * 3, "x": [0, 1], "y": [0, 1]}, "more than 5"),
        ({"kind": "grid", "heights": [[0.0] * 8] * 8, "x": [0, 1], "y": [0, 1], "degree": 4},
         "hill.degree"),
        ({"kind": "grid", "path": "missing.npy", "x": [0, 1], "y": [0, 1]}, "not found"),
    ],
)
def test_bad_hill_specs_are_refused(spec: dict, needle: str, tmp_path) -> None:
    with pytest.raises(HillError, match=needle.replace(".", r"\.")):
        hill_from_spec(spec, base_dir=tmp_path)


def test_grid_hill_refuses_nan() -> None:
    z = np.zeros((8, 8))
    z[3, 3] = np.nan
    with pytest.raises(HillError, match="finite"):
        GridHill(z, (0, 1), (0, 1))


def test_domain_checks_bounds() -> None:
    with pytest.raises(HillError, match="x_min < x_max"):
        Domain(1.0, 0.0, 0.0, 1.0)
    d = Domain(0.0, 1.0, 0.0, 2.0)
    assert d.contains([0.5, 2.0]) and not d.contains([1.1, 0.5])


def test_gaussian_curvature_of_a_sphere_cap() -> None:
    # h = sqrt(R^2 - x^2 - y^2) has K = 1 / R^2 everywhere (independent check of eq. 16).
    radius = 3.0

    class Cap(PaperHill):
        def gradient(self, q):
            q = np.asarray(q, dtype=float)
            return -q / np.sqrt(radius**2 - np.sum(q * q, -1))[..., None]

        def hessian(self, q):
            q = np.asarray(q, dtype=float)
            z = np.sqrt(radius**2 - np.sum(q * q, -1))[..., None, None]
            return -(np.eye(2) / z + q[..., :, None] * q[..., None, :] / z**3)

    q = np.array([[0.0, 0.0], [0.5, -1.0], [1.2, 0.7]])
    np.testing.assert_allclose(gaussian_curvature(Cap(), q), 1 / radius**2, rtol=1e-12)
    np.testing.assert_array_equal(curvature_sign(Cap(), q), [-1 * -1] * 3)


def test_curvature_of_the_paper_hill_matches_its_closed_form() -> None:
    """On h = 3y + sin u, u = x (1 + y): det Hess h = cos u (2 u sin u - cos u) and
    grad h = (cos u (1 + y), 3 + x cos u), worked out by hand; K = det / (1 + |g|^2)^2."""
    rng = np.random.default_rng(3)
    q = PAPER.domain.sample(rng, 300)
    x, y = q[:, 0], q[:, 1]
    u = x * (1 + y)
    det = np.cos(u) * (2 * u * np.sin(u) - np.cos(u))
    slope2 = (np.cos(u) * (1 + y)) ** 2 + (3 + x * np.cos(u)) ** 2
    np.testing.assert_array_equal(curvature_sign(PAPER, q), np.sign(det))
    np.testing.assert_allclose(gaussian_curvature(PAPER, q), det / (1 + slope2) ** 2,
                               rtol=1e-10, atol=1e-14)
