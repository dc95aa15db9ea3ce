"""Digital elevation models (DEMs) in metres as hills: ``{"kind": "dem", ...}``.

A DEM is a raster of elevations with a cell size in metres. It becomes a hill whose plan
units are metres (or ``plan_unit_m`` metres each), with heights in the same unit, so that
slopes are the terrain's own: 20 degrees in the DEM is 20 degrees for the planners, the
simulator and the physics robots. The surface is the grid's B-spline (``convnav.grid_hill``,
``convnav.spline``).

Spec fields (``hill_from_spec``; every name is checked and errors name ``hill.<field>``):

* ``path`` or ``sample`` (one of them): a ``.npy``, ``.npz`` or GeoTIFF (``.tif``,
  ``.tiff``: needs the ``[dem]`` extra, tifffile) file; or the name of a DEM that ships
  with matplotlib (``jacksboro_fault_dem.npz``);
* ``array``: the array of a ``.npz`` that holds several (``elevation`` when present);
* ``cell_m`` (required): cell size in metres, one number or [dx, dy] (x along columns, y
  along rows);
* ``z_unit_m`` (1): metres per stored height unit (0.3048 for feet);
* ``first_row`` (``north``): the edge the file's first row lies on, ``north`` (the raster
  convention) or ``south``;
* ``crop``: [row0, row1, col0, col1], the file's rows row0 .. row1 - 1 and columns
  col0 .. col1 - 1, counted as stored;
* ``resample_m``: resample to this cell size in metres (cubic; low-passed first where the
  grid gets coarser);
* ``smooth_m`` (0): Gaussian smoothing of the heights, its standard deviation in metres
  (quantized DEMs hold 1 m steps);
* ``plan_unit_m`` (1): metres per plan unit; ``origin`` ([0, 0]): the plan coordinates of
  the south-west node;
* ``min_slope_deg`` (1): the slope below which ground counts as flat (``convnav.flat``);
* ``max_slope_deg`` (20, the robot's measured limit): the steepest slope plans may cross;
* ``degree`` (5): the spline degree, 3 or 5;
* ``nodata``: the stored value that marks a cell without data (a GeoTIFF's ``GDAL_NODATA``
  tag when absent; null: none). Cells without data (that value, NaN or infinite) are
  refused with the file's rows and columns that hold them, to be cropped out. With no
  ``nodata`` given, a raster holding one of the usual markers (NODATA_MARKERS: SRTM's
  -32768, -9999, float32's lowest) is refused too, so that a void never becomes a cliff;
* ``sha256``: the SHA-256 of the processed heights, checked when given, always written.

A plan written on a DEM records its source by an absolute path (or the sample's name) and
the heights' digest, so it stays valid wherever it is moved, and reading it on other
heights is refused.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from convnav.errors import HillError
from convnav.flat import DEFAULT_MIN_SLOPE_DEG, ROBOT_MAX_SLOPE_DEG
from convnav.grid_hill import GridHill
from convnav.raster import check_raster_shape, check_voids, read_raster

FloatArray = NDArray[np.float64]
SAMPLES = ("jacksboro_fault_dem.npz",)
DEM_FIELDS = ("kind", "path", "sample", "array", "cell_m", "z_unit_m", "first_row", "crop",
              "resample_m", "smooth_m", "plan_unit_m", "origin", "min_slope_deg",
              "max_slope_deg", "degree", "nodata", "sha256")


def _number(spec: dict[str, Any], key: str, default: float | None, *, low: float = 0.0,
            strict: bool = True, high: float | None = None) -> float | None:
    v = spec.get(key, default)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise HillError(f"`hill.{key}` must be a finite number, got {v!r}")
    if v < low or (strict and v == low) or (high is not None and v > high):
        bound = f"{'>' if strict else '>='} {low:g}" + (f" and <= {high:g}" if high else "")
        raise HillError(f"`hill.{key}` must be {bound}, got {v!r}")
    return float(v)


def _pair(spec: dict[str, Any], key: str) -> tuple[float, float] | None:
    v = spec.get(key)
    if v is None:
        return None
    if isinstance(v, int | float) and not isinstance(v, bool):
        v = [v, v]
    if (not isinstance(v, list) or len(v) != 2
            or not all(isinstance(a, int | float) and not isinstance(a, bool)
                       and math.isfinite(a) for a in v)):
        raise HillError(f"`hill.{key}` must be a number or [x, y] of two numbers, got {v!r}")
    return float(v[0]), float(v[1])


def source_path(spec: dict[str, Any], base_dir: str | Path | None) -> Path:
    """The file a DEM spec names: ``sample`` from matplotlib, or ``path`` (relative to
    ``base_dir``), absolute."""
    has_path, has_sample = "path" in spec, "sample" in spec
    if has_path == has_sample:
        raise HillError("a DEM hill needs exactly one of `hill.path` and `hill.sample`")
    if has_sample:
        name = spec["sample"]
        if name not in SAMPLES:
            raise HillError(f"`hill.sample` must be one of {list(SAMPLES)}, got {name!r}")
        from matplotlib import cbook

        return Path(cbook.get_sample_data(name, asfileobj=False)).absolute()
    raw = spec["path"]
    if not isinstance(raw, str) or not raw:
        raise HillError(f"`hill.path` must be a file name, got {raw!r}")
    p = Path(raw).expanduser()
    if not p.is_absolute() and base_dir is not None:
        p = Path(base_dir) / p
    return p.absolute()


def _crop(z: NDArray[Any], crop: Any) -> NDArray[Any]:
    if crop is None:
        return z
    if (not isinstance(crop, list) or len(crop) != 4
            or not all(isinstance(v, int) and not isinstance(v, bool) for v in crop)):
        raise HillError(f"`hill.crop` must be [row0, row1, col0, col1] of integers, "
                        f"got {crop!r}")
    r0, r1, c0, c1 = crop
    ny, nx = z.shape
    if not (0 <= r0 < r1 <= ny and 0 <= c0 < c1 <= nx):
        raise HillError(f"`hill.crop` {crop} must satisfy 0 <= row0 < row1 <= {ny} and "
                        f"0 <= col0 < col1 <= {nx} (the file's raster)")
    return z[r0:r1, c0:c1]


def heights_digest(z: FloatArray) -> str:
    """SHA-256 of a height grid (float64, C order, with its shape)."""
    a = np.ascontiguousarray(z, dtype=np.float64)
    return hashlib.sha256(f"{a.shape[0]}x{a.shape[1]}:".encode() + a.tobytes()).hexdigest()


def _resample(z: FloatArray, cell: tuple[float, float], target: float
              ) -> tuple[FloatArray, tuple[float, float]]:
    """z resampled to cells of about ``target`` metres (cubic), low-passed first where it
    gets coarser; the new cell sizes (dx, dy)."""
    from scipy import ndimage

    ny, nx = z.shape
    new = (max(round((ny - 1) * cell[1] / target) + 1, 2),
           max(round((nx - 1) * cell[0] / target) + 1, 2))
    check_raster_shape(new, "`hill.resample_m`")
    sigma = [max(0.0, 0.5 * (target / c - 1.0)) for c in (cell[1], cell[0])]
    if any(s > 0 for s in sigma):
        z = ndimage.gaussian_filter(z, sigma, mode="nearest")
    # zoom's output shape is round(n * factor), and with grid_mode False its first and last
    # samples fall on the first and last nodes
    out = ndimage.zoom(z, (new[0] / ny, new[1] / nx), order=3, mode="nearest", grid_mode=False)
    return out, ((nx - 1) * cell[0] / (new[1] - 1), (ny - 1) * cell[1] / (new[0] - 1))


class DemHill(GridHill):
    """A DEM as a hill (see the module docstring). Plan units are ``plan_unit_m`` metres."""

    def __init__(self, heights_plan: FloatArray, x_range: tuple[float, float],
                 y_range: tuple[float, float], *, degree: int, spec: dict[str, Any],
                 cell_m: tuple[float, float], plan_unit_m: float, min_slope_deg: float,
                 max_slope_deg: float = ROBOT_MAX_SLOPE_DEG) -> None:
        self._spec = spec
        self.cell_m = cell_m
        self.plan_unit_m = plan_unit_m
        self.min_slope = math.tan(math.radians(min_slope_deg))
        self.max_slope = math.tan(math.radians(max_slope_deg))
        self.reach_fraction = 0.0  # no data beyond the edge: robots stop there
        super().__init__(heights_plan, x_range, y_range, degree=degree)

    def _check_slope(self) -> None:
        """Flat ground is allowed on a DEM: robots stop there (``convnav.flat``)."""

    def spec(self) -> dict[str, Any]:
        """The plan file's hill object: the spec with an absolute path and the digest."""
        return dict(self._spec)


def dem_from_spec(spec: dict[str, Any], base_dir: str | Path | None = None) -> DemHill:
    """Build the DemHill a ``{"kind": "dem", ...}`` spec describes (module docstring)."""
    extra = sorted(set(spec) - set(DEM_FIELDS))
    if extra:
        raise HillError(f"`hill.{extra[0]}` is not a field of a DEM hill (allowed: "
                        f"{sorted(DEM_FIELDS)})")
    path = source_path(spec, base_dir)
    cell = _pair(spec, "cell_m")
    if cell is None:
        raise HillError("`hill.cell_m` is required: the DEM's cell size in metres "
                        "(a number, or [dx, dy])")
    if min(cell) <= 0:
        raise HillError(f"`hill.cell_m` must be > 0, got {spec['cell_m']!r}")
    z_unit = _number(spec, "z_unit_m", 1.0)
    plan_unit = _number(spec, "plan_unit_m", 1.0)
    smooth = _number(spec, "smooth_m", 0.0, strict=False)
    resample = _number(spec, "resample_m", None)
    min_slope = _number(spec, "min_slope_deg", DEFAULT_MIN_SLOPE_DEG, strict=False,
                        high=45.0)
    max_slope = _number(spec, "max_slope_deg", ROBOT_MAX_SLOPE_DEG, high=89.0)
    first = spec.get("first_row", "north")
    if first not in ("north", "south"):
        raise HillError(f"`hill.first_row` must be 'north' or 'south', got {first!r}")
    degree = spec.get("degree", 5)
    if isinstance(degree, bool) or degree not in (3, 5):
        raise HillError(f"`hill.degree` must be the integer 3 or 5, got {degree!r}")
    origin = _pair(spec, "origin") or (0.0, 0.0)
    array = spec.get("array")
    if array is not None and not isinstance(array, str):
        raise HillError(f"`hill.array` must be a string, got {array!r}")
    assert z_unit is not None and plan_unit is not None and smooth is not None
    assert min_slope is not None
    if max_slope is not None and max_slope <= min_slope:
        raise HillError(f"`hill.max_slope_deg` ({max_slope:g}) must exceed `hill.min_slope_deg` "
                        f"({min_slope:g})")
    stored, tagged = read_raster(path, array)
    declared = "nodata" in spec
    nodata = (_number(spec, "nodata", None, low=-math.inf, strict=False) if declared
              else tagged)
    crop = spec.get("crop")
    raw = _crop(stored, crop)
    check_voids(raw, nodata, declared, f"DEM {path}",
                (crop[0], crop[2]) if crop is not None else (0, 0))
    z = np.asarray(raw, dtype=float) * z_unit
    if first == "north":
        z = z[::-1]
    if resample is not None:
        z, cell = _resample(z, cell, resample)
    if smooth > 0:
        from scipy import ndimage

        z = ndimage.gaussian_filter(z, (smooth / cell[1], smooth / cell[0]), mode="nearest")
    digest = heights_digest(z)
    want = spec.get("sha256")
    if want is not None and want != digest:
        raise HillError(f"`hill.sha256`: the DEM {path} with these settings has heights "
                        f"{digest[:12]}..., not the {str(want)[:12]}... the plan was made "
                        "on")
    ny, nx = z.shape
    dx, dy = cell[0] / plan_unit, cell[1] / plan_unit
    out = {k: v for k, v in spec.items() if k not in ("path", "sample", "sha256")}
    out = {"kind": "dem", **({"sample": spec["sample"]} if "sample" in spec
                            else {"path": str(path)}), **out, "sha256": digest}
    try:
        return DemHill(z / plan_unit, (origin[0], origin[0] + (nx - 1) * dx),
                       (origin[1], origin[1] + (ny - 1) * dy), degree=degree, spec=out,
                       cell_m=cell, plan_unit_m=plan_unit, min_slope_deg=min_slope,
                       max_slope_deg=float(max_slope or ROBOT_MAX_SLOPE_DEG))
    except HillError as exc:
        raise HillError(f"DEM {path}: {exc}") from None


def jacksboro_spec(crop: list[int] | None = None, **fields: Any) -> dict[str, Any]:
    """The spec of the SRTM DEM that ships with matplotlib (3 arc-second cells: 74.4 m
    east-west and 92.6 m north-south at its latitude, 36.6 N), optionally cropped."""
    spec: dict[str, Any] = {"kind": "dem", "sample": "jacksboro_fault_dem.npz",
                            "cell_m": [JACKSBORO_CELL_M[0], JACKSBORO_CELL_M[1]]}
    if crop is not None:
        spec["crop"] = list(crop)
    spec.update(fields)
    return spec


# 3 arc-seconds at latitude 36.59 N (the raster's centre), WGS 84: 1 degree of longitude is
# 111.32 km x cos(lat), of latitude 110.99 km there.
JACKSBORO_CELL_M = (round(111_320.0 * math.cos(math.radians(36.59)) / 1200.0, 2),
                    round(110_990.0 / 1200.0, 2))
