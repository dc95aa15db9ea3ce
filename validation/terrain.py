"""A convnav hill as a MuJoCo heightfield.

Units: plan units (x, y, h) become metres by x_m = L x, y_m = L y, z_m = S h, with
L = ``horizontal_m`` and S = ``vertical_m``. The paper hill's raw slopes (|grad h| ~ 1 to
10) are far too steep to drive; S / L = 0.05 maps them to slopes of ~3 to 27 degrees. The
defaults, L = 10 m and S = 0.5 m, make the paper's map 40 m x 25 m.

The grid covers the hill's domain plus ``margin`` plan units on every side (particles wander
out of the domain), sampled every ``cell_m`` metres. MuJoCo facts respected here:
heightfield rows run along y and columns along x; each cell is split into two triangles;
``hfield_data`` written at runtime is not normalized by MuJoCo, so it is written already
normalized to [0, 1], with the elevation range in the hfield's size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from convnav.errors import InvalidParameterError, check_number
from convnav.hill import Hill

# Contact parameters of the terrain and of the robots' wheels and caster (scene.py writes
# them into models/robot_body.xml; MuJoCo averages a pair's): stiff and load-independent,
# see that file.
CONTACT = 'solref="0.02 1" solimp="0.99 0.995 0.0001"'
MAX_CELLS = 16_000_000  # 128 MB of float64 heights; MuJoCo stores them again as float32
CHUNK_POINTS = 262_144


@dataclass(frozen=True)
class TerrainScale:
    """How plan units map to metres, and how finely the heightfield samples the hill."""

    horizontal_m: float = 10.0
    vertical_m: float = 0.5
    cell_m: float = 0.05
    margin: float = 0.25
    base_m: float = 0.5

    def __post_init__(self) -> None:
        for name in ("horizontal_m", "vertical_m", "cell_m", "base_m"):
            check_number(name, getattr(self, name), low=0.0, strict=True)
        check_number("margin", self.margin, low=0.0)


@dataclass(frozen=True)
class Terrain:
    """A sampled heightfield of a hill, in metres, ready for MuJoCo.

    ``heights_m`` has shape (nrow, ncol): row i is y = y_min + i * dy, column j is
    x = x_min + j * dx (plan units). ``z_min_m`` is the lowest sampled elevation, where the
    heightfield geom sits; ``z_range_m`` its elevation range.
    """

    hill: Hill
    scale: TerrainScale
    x_range: tuple[float, float]
    y_range: tuple[float, float]
    heights_m: NDArray[np.float64]

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns) of the heightfield: rows along y, columns along x."""
        return (self.heights_m.shape[0], self.heights_m.shape[1])

    @property
    def z_min_m(self) -> float:
        """The lowest terrain height [m]."""
        return float(self.heights_m.min())

    @property
    def z_range_m(self) -> float:
        """Highest minus lowest terrain height [m]."""
        return max(float(self.heights_m.max() - self.heights_m.min()), 1e-9)

    @property
    def center_m(self) -> tuple[float, float]:
        """The map centre in the world frame [m]."""
        s = self.scale.horizontal_m
        return (0.5 * s * (self.x_range[0] + self.x_range[1]),
                0.5 * s * (self.y_range[0] + self.y_range[1]))

    @property
    def half_size_m(self) -> tuple[float, float]:
        """Half the map's size along x and y [m]."""
        s = self.scale.horizontal_m
        return (0.5 * s * (self.x_range[1] - self.x_range[0]),
                0.5 * s * (self.y_range[1] - self.y_range[0]))

    def to_world(self, q: ArrayLike) -> NDArray[np.float64]:
        """Plan units (..., 2) -> metres (..., 2)."""
        return np.asarray(q, dtype=float) * self.scale.horizontal_m

    def to_plan(self, xy_m: ArrayLike) -> NDArray[np.float64]:
        """Metres (..., 2) -> plan units (..., 2)."""
        return np.asarray(xy_m, dtype=float) / self.scale.horizontal_m

    def surface_m(self, q: ArrayLike) -> NDArray[np.float64]:
        """The scaled analytic surface S h(q) at plan points q (..., 2), in metres."""
        return self.scale.vertical_m * self.hill.height(q)

    def covers(self, q: ArrayLike) -> NDArray[np.bool_]:
        """True where plan points lie on the heightfield."""
        a = np.asarray(q, dtype=float)
        return np.asarray((a[..., 0] >= self.x_range[0]) & (a[..., 0] <= self.x_range[1])
                          & (a[..., 1] >= self.y_range[0]) & (a[..., 1] <= self.y_range[1]))

    def normalized(self) -> NDArray[np.float64]:
        """hfield_data for MuJoCo: (heights - z_min) / z_range in [0, 1], row-major."""
        return (self.heights_m - self.z_min_m) / self.z_range_m

    def mjcf(self, name: str = "terrain") -> tuple[str, str]:
        """(asset, worldbody) MJCF snippets for the heightfield and its geom."""
        nrow, ncol = self.shape
        rx, ry = self.half_size_m
        cx, cy = self.center_m
        asset = (f'<hfield name="{name}" nrow="{nrow}" ncol="{ncol}" '
                 f'size="{rx:.9g} {ry:.9g} {self.z_range_m:.9g} {self.scale.base_m:.9g}"/>')
        geom = (f'<geom name="{name}" type="hfield" hfield="{name}" '
                f'pos="{cx:.9g} {cy:.9g} {self.z_min_m:.9g}" condim="3" friction="1 0.01 0.001" '
                f'{CONTACT}/>')
        return asset, geom


DEM_TERRAIN_CELLS = 4_000_000  # a DEM's heightfield: at most this many cells (~48 MB)


def terrain_scale_for(hill: Hill) -> TerrainScale:
    """How ``hill`` becomes terrain. An abstract hill (the paper's, a grid): the paper
    terrain's TerrainScale() (10 m per plan unit across, 0.5 m up, 5 cm cells). A DEM
    (``hill.plan_unit_m``): its own metres both ways, so slopes are the terrain's own,
    cells of 5 cm or, where the map is large, as fine as DEM_TERRAIN_CELLS allows (2 m on
    the shipped 3.7 x 4.6 km crop), and no margin: beyond its edge there is no data."""
    unit = getattr(hill, "plan_unit_m", None)
    if unit is None:
        return TerrainScale()
    d = hill.domain
    area = (d.x_max - d.x_min) * (d.y_max - d.y_min) * unit * unit
    cell = max(0.05, math.sqrt(area / DEM_TERRAIN_CELLS))
    return TerrainScale(horizontal_m=unit, vertical_m=unit, cell_m=round(cell, 4), margin=0.0)


def build_terrain(hill: Hill, scale: TerrainScale | None = None,
                  region: tuple[float, float, float, float] | None = None) -> Terrain:
    """Sample ``hill`` on a grid of ``cell_m`` metres over its domain plus the margin, or
    over ``region`` (x_min, x_max, y_min, y_max in plan units) where given."""
    scale = scale or terrain_scale_for(hill)
    d = hill.domain
    x0, x1 = d.x_min - scale.margin, d.x_max + scale.margin
    y0, y1 = d.y_min - scale.margin, d.y_max + scale.margin
    if region is not None:
        x0, x1, y0, y1 = region
    step = scale.cell_m / scale.horizontal_m
    ncol = math.ceil((x1 - x0) / step - 1e-9) + 1
    nrow = math.ceil((y1 - y0) / step - 1e-9) + 1
    if nrow * ncol > MAX_CELLS:
        raise InvalidParameterError(
            f"hill.domain: the terrain would need {nrow} x {ncol} heightfield samples at "
            f"{scale.cell_m} m (limit {MAX_CELLS}); use a smaller domain or a coarser cell_m")
    x1, y1 = x0 + (ncol - 1) * step, y0 + (nrow - 1) * step
    xs, ys = np.linspace(x0, x1, ncol), np.linspace(y0, y1, nrow)
    heights = np.empty((nrow, ncol))
    rows = max(1, CHUNK_POINTS // ncol)  # a large heightfield is sampled a band at a time
    for i in range(0, nrow, rows):
        gx, gy = np.meshgrid(xs, ys[i:i + rows])
        heights[i:i + rows] = scale.vertical_m * hill.height(np.stack([gx, gy], axis=-1))
    if not np.all(np.isfinite(heights)):
        raise InvalidParameterError("the hill gives non-finite heights on the terrain grid")
    share = _steep_share(heights, scale.cell_m)
    if share > MAX_CLIFF_SHARE:
        raise InvalidParameterError(
            f"hill: {share:.1%} of the terrain is steeper than {MAX_TERRAIN_SLOPE_DEG:g} deg, "
            "beyond which no robot of models/ drives (it slides and tips above 30): cliffs "
            f"for the testbed, not terrain (at most {MAX_CLIFF_SHARE:.0%} may be)")
    return Terrain(hill, scale, (x0, x1), (y0, y1), heights)


# Cells steeper than this are cliffs to the robot. A real DEM has a few (the Jacksboro crop:
# 6 in a million, up to 48 deg, where the planners do not go since their ceiling is 20 deg);
# a terrain with more than 1% of them is refused.
MAX_TERRAIN_SLOPE_DEG = 45.0
MAX_CLIFF_SHARE = 0.01


def _steep_share(heights: NDArray[np.float64], cell_m: float) -> float:
    """The share of neighbouring heightfield samples with a slope beyond
    MAX_TERRAIN_SLOPE_DEG between them."""
    limit = math.tan(math.radians(MAX_TERRAIN_SLOPE_DEG)) * cell_m
    steep = sum(int(np.count_nonzero(np.abs(np.diff(heights, axis=a)) > limit)) for a in (0, 1))
    pairs = heights.shape[0] * (heights.shape[1] - 1) + heights.shape[1] * (heights.shape[0] - 1)
    return steep / max(pairs, 1)


def terrain_model(terrain: Terrain, extra_assets: str = "", extra_bodies: str = "",
                  timestep: float = 0.005) -> Any:
    """A MuJoCo model of the terrain alone (plus optional MJCF), its heightfield written."""
    import mujoco

    asset, geom = terrain.mjcf()
    xml = f"""<mujoco model="convnav_terrain">
  <option timestep="{timestep}"/>
  <asset>{asset}{extra_assets}</asset>
  <worldbody>
    <light pos="0 0 50" dir="0 0 -1"/>
    {geom}
    {extra_bodies}
  </worldbody>
</mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    model.hfield_data[:] = terrain.normalized().ravel()
    return model
