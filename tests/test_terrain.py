"""validation.terrain: the heightfield matches the scaled analytic surface (checked with
mj_ray), respects MuJoCo's layout, and refuses bad scales."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from convnav.errors import InvalidParameterError
from tests.problems import PAPER
from validation.terrain import TerrainScale, build_terrain, terrain_model


def _ray_heights(model, xy: np.ndarray, top: float = 50.0) -> np.ndarray:
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    gid = np.zeros(1, dtype=np.int32)
    out = np.empty(len(xy))
    for i, (x, y) in enumerate(xy):
        dist = mujoco.mj_ray(model, data, np.array([x, y, top]), np.array([0.0, 0.0, -1.0]),
                             None, 1, -1, gid)
        assert dist >= 0, "the ray missed the terrain"
        out[i] = top - dist
    return out


def test_heightfield_matches_the_scaled_surface() -> None:
    """Each cell is two flat triangles, so the error is the linear-interpolation error,
    at most cell^2 / 8 * |d2z/dxy2| * 2; with 5 cm cells, S = 0.5 m, L = 10 m and
    |H| <= ~12 on the paper hill that is ~4e-5 m (measured max 3.3e-5 m over 2000 points).
    Tolerance 1e-4 m."""
    terrain = build_terrain(PAPER)
    model = terrain_model(terrain)
    rng = np.random.default_rng(0)
    q = PAPER.domain.sample(rng, 2000)
    z = _ray_heights(model, terrain.to_world(q))
    err = np.abs(z - terrain.surface_m(q))
    assert err.max() < 1e-4


def test_layout_rows_along_y_and_margin() -> None:
    terrain = build_terrain(PAPER, TerrainScale(cell_m=0.1, margin=0.2))
    nrow, ncol = terrain.shape
    d = PAPER.domain
    assert terrain.x_range[0] == pytest.approx(d.x_min - 0.2)
    assert terrain.y_range[0] == pytest.approx(d.y_min - 0.2)
    assert (ncol - 1) * 0.01 == pytest.approx(terrain.x_range[1] - terrain.x_range[0])
    assert (nrow - 1) * 0.01 == pytest.approx(terrain.y_range[1] - terrain.y_range[0])
    assert ncol > nrow  # the paper map is wider (x) than tall (y)
    norm = terrain.normalized()
    assert norm.min() == 0.0 and norm.max() == 1.0
    # A point just outside the domain (inside the margin) is still on the terrain.
    model = terrain_model(terrain)
    q = np.array([[d.x_max + 0.1, d.y_min - 0.1]])
    assert terrain.covers(q).all()
    z = _ray_heights(model, terrain.to_world(q))
    assert abs(z[0] - terrain.surface_m(q)[0]) < 1e-3


@pytest.mark.parametrize("field", ["horizontal_m", "vertical_m", "cell_m", "base_m"])
def test_bad_scales_are_refused(field: str) -> None:
    with pytest.raises(InvalidParameterError, match=field):
        TerrainScale(**{field: 0.0})
    with pytest.raises(InvalidParameterError, match="margin"):
        TerrainScale(margin=-1.0)
