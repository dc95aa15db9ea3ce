"""A hill interpolated from a regular grid of heights (a DEM or heightmap)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from convnav.errors import HillError
from convnav.hill import Domain, as_points, sym3
from convnav.spline import UniformSpline

FloatArray = NDArray[np.float64]
# where grad h and the Hessian sit in a spline table (T[..., b, a] = d^(a+b) h / dx^a dy^b)
_GRADIENT_ROWS, _GRADIENT_COLS = np.array([0, 1]), np.array([1, 0])
_HESSIAN_ROWS, _HESSIAN_COLS = np.array([[0, 1], [1, 2]]), np.array([[2, 1], [1, 0]])
CHUNK = 65536  # points per spline call when a whole lattice is checked


class GridHill:
    """A hill interpolated from a regular grid of heights (a DEM or heightmap).

    ``heights`` has shape (ny, nx): rows run along y and columns along x, the same
    convention as a MuJoCo heightfield and as ``numpy.meshgrid(x, y)``. The surface is the
    interpolating tensor-product B-spline of degree ``degree`` on the grid's nodes
    (``convnav.spline``: 5 by default, quintic, so the Hessian and the third derivatives
    that the divergence gradients need are continuous; 3 gives a bicubic spline, C2).
    Heights are in plan units, the same units as x and y. Every query costs the same
    whatever the grid's size, and T-OPT's CasADi model is the same surface.

    Just outside the grid the spline continues smoothly (mirror-extended coefficients);
    the domain says where the data is.
    """

    def __init__(
        self,
        heights: ArrayLike,
        x_range: tuple[float, float],
        y_range: tuple[float, float],
        *,
        degree: int = 5,
        source: str | None = None,
    ) -> None:
        raw = np.asarray(heights)
        if raw.dtype.kind not in "iuf":
            raise HillError(f"grid hill `heights` must be real numbers, got dtype {raw.dtype} "
                            "(complex, strings and objects are refused, not cast)")
        z = raw.astype(float)
        if z.ndim != 2:
            raise HillError(f"grid hill `heights` must be 2-D (ny, nx), got shape {z.shape}")
        if isinstance(degree, bool) or not isinstance(degree, int) or degree not in (3, 5):
            raise HillError(f"grid hill `degree` must be the integer 3 or 5, got {degree!r}")
        ny, nx = z.shape
        if nx <= degree or ny <= degree:
            raise HillError(
                f"grid hill `heights` needs more than {degree} points per axis for degree "
                f"{degree}, got shape {z.shape}"
            )
        if not np.all(np.isfinite(z)):
            raise HillError("grid hill `heights` must all be finite (found NaN or infinity)")
        self._domain = Domain(float(x_range[0]), float(x_range[1]),
                              float(y_range[0]), float(y_range[1]))
        self._x = np.linspace(self._domain.x_min, self._domain.x_max, nx)
        self._y = np.linspace(self._domain.y_min, self._domain.y_max, ny)
        self._heights = z
        self._degree = degree
        self.source = source
        self.spline = UniformSpline(z, self._domain.x_min, self._x[1] - self._x[0],
                                    self._domain.y_min, self._y[1] - self._y[0], degree)
        self._check_slope()

    def _check_slope(self) -> None:
        """Refuse a grid without slope somewhere on its map (flat, constant or plateaued):
        the power controller divides by |grad h|. Checked on a lattice twice as fine as the
        grid; a point counts as flat where |grad h| <= 1e-6 of the median over the lattice (or
        is at the level of round-off)."""
        d = self._domain
        xs = np.linspace(d.x_min, d.x_max, 2 * self._x.size - 1)
        ys = np.linspace(d.y_min, d.y_max, 2 * self._y.size - 1)
        q = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
        slope = np.concatenate([np.linalg.norm(self.gradient(q[i:i + CHUNK]), axis=-1)
                                for i in range(0, q.shape[0], CHUNK)])
        i = int(np.argmin(slope))
        extent = max(d.x_max - d.x_min, d.y_max - d.y_min)
        floor = 1e-9 * (1.0 + float(np.max(np.abs(self._heights)))) / extent  # round-off
        if slope[i] <= max(1e-6 * float(np.median(slope)), floor):
            raise HillError(
                f"grid hill has no slope at ({q[i, 0]:.6g}, {q[i, 1]:.6g}) (|grad h| = "
                f"{slope[i]:.3g}): the power controller needs grad h != 0 everywhere on the map")

    @classmethod
    def from_npy(
        cls,
        path: str | Path,
        x_range: tuple[float, float],
        y_range: tuple[float, float],
        *,
        degree: int = 5,
    ) -> GridHill:
        """Load heights of shape (ny, nx) from a .npy file: a regular file whose name ends
        in .npy and that starts with the .npy magic string (nothing else is opened)."""
        from convnav.raster import read_npy_stream, regular_file

        p = Path(path)
        if p.suffix != ".npy":
            raise HillError(f"grid hill file {p}: the name must end in .npy")
        regular_file(p, "grid hill file")
        try:
            with open(p, "rb") as fh:
                if fh.read(6) != b"\x93NUMPY":
                    raise HillError(f"grid hill file {p} is not a .npy array (no .npy header)")
                fh.seek(0)
                z = read_npy_stream(fh, f"grid hill file {p}")
        except OSError as exc:
            raise HillError(f"grid hill file {p} is not a readable .npy array: {exc}") from None
        return cls(z, x_range, y_range, degree=degree, source=str(Path(path).absolute()))

    @property
    def domain(self) -> Domain:
        """The rectangle the grid spans."""
        return self._domain

    @property
    def heights(self) -> FloatArray:
        """The grid of heights, shape (ny, nx) (a copy)."""
        return self._heights.copy()

    @property
    def degree(self) -> int:
        """The spline degree per axis: 5 (quintic) or 3 (bicubic)."""
        return self._degree

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx)."""
        return (self._heights.shape[0], self._heights.shape[1])

    def height(self, q: ArrayLike) -> FloatArray:
        """h(q) from the spline, shape (...)."""
        a = as_points(q)
        return self.spline.table(a, 0)[..., 0, 0]

    def gradient(self, q: ArrayLike) -> FloatArray:
        """grad h(q) from the spline, shape (..., 2)."""
        t = self.spline.table(as_points(q), 1)
        return t[..., _GRADIENT_ROWS, _GRADIENT_COLS]

    def hessian(self, q: ArrayLike) -> FloatArray:
        """The spline's Hessian at q, shape (..., 2, 2)."""
        t = self.spline.table(as_points(q), 2)
        return t[..., _HESSIAN_ROWS, _HESSIAN_COLS]

    def gradient_and_hessian(self, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(grad h, Hessian) at q from one pass over the spline: (..., 2), (..., 2, 2)."""
        t = self.spline.table(as_points(q), 2)
        return t[..., _GRADIENT_ROWS, _GRADIENT_COLS], t[..., _HESSIAN_ROWS, _HESSIAN_COLS]

    def compiled_rhs(self, live: NDArray[np.bool_], ctl: tuple[float, ...]) -> Any:
        """The simulator's compiled right-hand side for one segment, or None
        (``UniformSpline.compiled_rhs``)."""
        return self.spline.compiled_rhs(live, ctl)

    def derivative_bounds(self, lo: ArrayLike, hi: ArrayLike
                          ) -> tuple[FloatArray, FloatArray]:
        """Bounds on ||H|| and ||dH/dq_k|| over a box (``UniformSpline.derivative_bounds``),
        for the path-wise D_m proof (``convnav.pathcheck``)."""
        return self.spline.derivative_bounds(lo, hi)

    def third_derivatives(self, q: ArrayLike) -> FloatArray:
        """The spline's third derivatives at q, shape (..., 2, 2, 2)."""
        t = self.spline.table(as_points(q), 3)
        return sym3(t[..., 0, 3], t[..., 1, 2], t[..., 2, 1], t[..., 3, 0])

    def spec(self) -> dict[str, Any]:
        """The plan file's hill object (heights inline unless loaded from a file)."""
        d = self._domain
        out: dict[str, Any] = {"kind": "grid"}
        if self.source is not None:
            out["path"] = self.source
        else:
            out["heights"] = self._heights.tolist()
        out["x"] = [d.x_min, d.x_max]
        out["y"] = [d.y_min, d.y_max]
        if self._degree != 5:
            out["degree"] = self._degree
        if self.source is not None:
            from convnav.dem import heights_digest

            out["sha256"] = heights_digest(self._heights)
        return out


def cell_side(hill: object) -> float | None:
    """A grid hill's smaller cell side (its plan units), None for a hill without a grid."""
    spline = getattr(hill, "spline", None)
    return None if spline is None else float(min(spline.dx, spline.dy))
