"""Smooth hills h(x, y): the paper's analytic hill and hills from a grid of heights.

Notation (paper sec. 2.2): q = (x, y) is a position in plan units, h(q) the height,
g = grad h (shape (..., 2)), H the Hessian (shape (..., 2, 2)) and T the tensor of third
derivatives, T[..., i, j, k] = d^3 h / dq_i dq_j dq_k (shape (..., 2, 2, 2)). Third
derivatives are needed because the divergence metrics are built from H, so their gradients
with respect to position involve T.

Every hill is vectorized: a query ``q`` of shape (..., 2) gives results with leading shape
(...). Gaussian curvature is eq. (16); its sign decides where strict contraction is
possible (eq. 17).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from convnav.errors import HillError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Domain:
    """The rectangle [x_min, x_max] x [y_min, y_max] on which a hill is defined (plan units)."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float

    def __post_init__(self) -> None:
        for name in ("x_min", "x_max", "y_min", "y_max"):
            if not math.isfinite(getattr(self, name)):
                raise HillError(f"domain `{name}` must be finite, got {getattr(self, name)!r}")
        if not self.x_min < self.x_max:
            raise HillError(f"domain needs x_min < x_max, got [{self.x_min}, {self.x_max}]")
        if not self.y_min < self.y_max:
            raise HillError(f"domain needs y_min < y_max, got [{self.y_min}, {self.y_max}]")

    def contains(self, q: ArrayLike) -> NDArray[np.bool_]:
        """True where q (shape (..., 2)) lies in the closed rectangle."""
        a = np.asarray(q, dtype=float)
        return (
            (a[..., 0] >= self.x_min)
            & (a[..., 0] <= self.x_max)
            & (a[..., 1] >= self.y_min)
            & (a[..., 1] <= self.y_max)
        )

    def sample(self, rng: np.random.Generator, size: int) -> FloatArray:
        """``size`` points drawn uniformly in the rectangle, shape (size, 2)."""
        x = rng.uniform(self.x_min, self.x_max, size)
        y = rng.uniform(self.y_min, self.y_max, size)
        return np.stack([x, y], axis=-1)


@runtime_checkable
class Hill(Protocol):
    """A C2 (or smoother) height function on a rectangular domain, vectorized over points."""

    @property
    def domain(self) -> Domain:
        """The map: the rectangle where the hill is defined."""
        ...

    def height(self, q: ArrayLike) -> FloatArray:
        """h(q); q shape (..., 2) -> (...)."""
        ...

    def gradient(self, q: ArrayLike) -> FloatArray:
        """grad h(q); shape (..., 2)."""
        ...

    def hessian(self, q: ArrayLike) -> FloatArray:
        """Hessian of h at q; shape (..., 2, 2), symmetric."""
        ...

    def third_derivatives(self, q: ArrayLike) -> FloatArray:
        """T[..., i, j, k] = d^3 h / dq_i dq_j dq_k; shape (..., 2, 2, 2), fully symmetric."""
        ...

    def spec(self) -> dict[str, Any]:
        """The plan file's ``hill`` object that rebuilds this hill."""
        ...


def _as_points(q: ArrayLike) -> FloatArray:
    a = np.asarray(q, dtype=float)
    if a.ndim == 0 or a.shape[-1] != 2:
        raise HillError(f"points must have shape (..., 2), got {a.shape}")
    return a


def _sym3(
    fxxx: FloatArray, fxxy: FloatArray, fxyy: FloatArray, fyyy: FloatArray
) -> FloatArray:
    t = np.empty((*fxxx.shape, 2, 2, 2))
    t[..., 0, 0, 0] = fxxx
    t[..., 0, 0, 1] = t[..., 0, 1, 0] = t[..., 1, 0, 0] = fxxy
    t[..., 0, 1, 1] = t[..., 1, 0, 1] = t[..., 1, 1, 0] = fxyy
    t[..., 1, 1, 1] = fyyy
    return t


def _sym2(fxx: FloatArray, fxy: FloatArray, fyy: FloatArray) -> FloatArray:
    h = np.empty((*fxx.shape, 2, 2))
    h[..., 0, 0] = fxx
    h[..., 0, 1] = h[..., 1, 0] = fxy
    h[..., 1, 1] = fyy
    return h


PAPER_DOMAIN = Domain(-2.0, 2.0, 0.0, 2.5)


@dataclass(frozen=True)
class PaperHill:
    """The paper's hill, eq. (24): h(x, y) = 3 y + sin(x + x y) on [-2, 2] x [0, 2.5].

    Its gradient never vanishes on the domain (dh/dy = 3 + x cos(x + x y) >= 1), so the
    power controller is defined everywhere on it. The formula is analytic, so queries
    outside the domain (particles that wander off) are still answered exactly.
    """

    @property
    def domain(self) -> Domain:
        """The paper's map [-2, 2] x [0, 2.5]."""
        return PAPER_DOMAIN

    def height(self, q: ArrayLike) -> FloatArray:
        """h(q), shape (...)."""
        a = _as_points(q)
        x, y = a[..., 0], a[..., 1]
        return np.asarray(3.0 * y + np.sin(x + x * y), dtype=float)

    def gradient(self, q: ArrayLike) -> FloatArray:
        """grad h(q), shape (..., 2)."""
        a = _as_points(q)
        x, y = a[..., 0], a[..., 1]
        c = np.cos(x * (1.0 + y))
        out = np.empty(a.shape)
        out[..., 0] = c * (1.0 + y)
        out[..., 1] = 3.0 + c * x
        return out

    def hessian(self, q: ArrayLike) -> FloatArray:
        """The Hessian of h at q, shape (..., 2, 2)."""
        a = _as_points(q)
        x, y = a[..., 0], a[..., 1]
        u = x * (1.0 + y)
        s, c = np.sin(u), np.cos(u)
        return _sym2(-s * (1.0 + y) ** 2, -s * x * (1.0 + y) + c, -s * x**2)

    def third_derivatives(self, q: ArrayLike) -> FloatArray:
        """d^3 h / dq_i dq_j dq_k at q, shape (..., 2, 2, 2)."""
        a = _as_points(q)
        x, y = a[..., 0], a[..., 1]
        u = x * (1.0 + y)
        s, c = np.sin(u), np.cos(u)
        yp = 1.0 + y
        return _sym3(
            -c * yp**3,
            -c * x * yp**2 - 2.0 * s * yp,
            -c * x**2 * yp - 2.0 * s * x,
            -c * x**3,
        )

    def spec(self) -> dict[str, Any]:
        """The plan file's hill object: {"kind": "paper"}."""
        return {"kind": "paper"}


class GridHill:
    """A hill interpolated from a regular grid of heights (a DEM or heightmap).

    ``heights`` has shape (ny, nx): rows run along y and columns along x, the same
    convention as a MuJoCo heightfield and as ``numpy.meshgrid(x, y)``. The surface is an
    interpolating tensor-product spline of degree ``degree`` (5 by default: quintic, so the
    Hessian and the third derivatives that the divergence gradients need are continuous;
    3 gives a bicubic spline, C2). Heights are in plan units, the same units as x and y.

    Outside the grid the spline's boundary pieces are extended; the domain says where the
    data is.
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
        from scipy.interpolate import RectBivariateSpline

        z = np.asarray(heights, dtype=float)
        if z.ndim != 2:
            raise HillError(f"grid hill `heights` must be 2-D (ny, nx), got shape {z.shape}")
        if degree not in (3, 5):
            raise HillError(f"grid hill `degree` must be 3 or 5, got {degree!r}")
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
        self._source = source
        self._spline = RectBivariateSpline(self._x, self._y, z.T, kx=degree, ky=degree, s=0)

    @classmethod
    def from_npy(
        cls,
        path: str | Path,
        x_range: tuple[float, float],
        y_range: tuple[float, float],
        *,
        degree: int = 5,
    ) -> GridHill:
        """Load heights of shape (ny, nx) from a .npy file."""
        p = Path(path)
        try:
            z = np.load(p, allow_pickle=False)
        except FileNotFoundError:
            raise HillError(f"grid hill file not found: {p}") from None
        except (OSError, ValueError) as exc:
            raise HillError(f"grid hill file {p} is not a readable .npy array: {exc}") from None
        return cls(z, x_range, y_range, degree=degree, source=str(path))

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

    def _ev(self, q: ArrayLike, dx: int, dy: int) -> FloatArray:
        a = _as_points(q)
        flat = a.reshape(-1, 2)
        v = self._spline.ev(flat[:, 0], flat[:, 1], dx=dx, dy=dy)
        return np.asarray(v, dtype=float).reshape(a.shape[:-1])

    def height(self, q: ArrayLike) -> FloatArray:
        """h(q) from the spline, shape (...)."""
        return self._ev(q, 0, 0)

    def gradient(self, q: ArrayLike) -> FloatArray:
        """grad h(q) from the spline, shape (..., 2)."""
        return np.stack([self._ev(q, 1, 0), self._ev(q, 0, 1)], axis=-1)

    def hessian(self, q: ArrayLike) -> FloatArray:
        """The spline's Hessian at q, shape (..., 2, 2)."""
        return _sym2(self._ev(q, 2, 0), self._ev(q, 1, 1), self._ev(q, 0, 2))

    def third_derivatives(self, q: ArrayLike) -> FloatArray:
        """The spline's third derivatives at q, shape (..., 2, 2, 2)."""
        return _sym3(self._ev(q, 3, 0), self._ev(q, 2, 1), self._ev(q, 1, 2), self._ev(q, 0, 3))

    def spec(self) -> dict[str, Any]:
        """The plan file's hill object (heights inline unless loaded from a file)."""
        d = self._domain
        out: dict[str, Any] = {"kind": "grid"}
        if self._source is not None:
            out["path"] = self._source
        else:
            out["heights"] = self._heights.tolist()
        out["x"] = [d.x_min, d.x_max]
        out["y"] = [d.y_min, d.y_max]
        if self._degree != 5:
            out["degree"] = self._degree
        return out


def gaussian_curvature(hill: Hill, q: ArrayLike) -> FloatArray:
    """Gaussian curvature of the surface z = h(x, y), eq. (16); shape (...)."""
    g = hill.gradient(q)
    return curvature_numerator(hill, q) / (1.0 + np.sum(g * g, axis=-1)) ** 2


def curvature_numerator(hill: Hill, q: ArrayLike) -> FloatArray:
    """h_xx h_yy - h_xy^2, the numerator of eq. (16) that fixes the curvature's sign."""
    h = hill.hessian(q)
    return np.asarray(h[..., 0, 0] * h[..., 1, 1] - h[..., 0, 1] ** 2, dtype=float)


def curvature_sign(hill: Hill, q: ArrayLike) -> NDArray[np.int_]:
    """sign(K) in {-1, 0, 1}; with (17) it decides which p can give strict contraction."""
    return np.sign(curvature_numerator(hill, q)).astype(int)


HILL_KINDS = ("paper", "grid")


def hill_from_spec(spec: dict[str, Any], base_dir: str | Path | None = None) -> Hill:
    """Build the hill that a plan file's ``hill`` object describes.

    Kinds: ``{"kind": "paper"}`` (eq. 24) and ``{"kind": "grid", "path": "heights.npy" |
    "heights": [[...], ...], "x": [x_min, x_max], "y": [y_min, y_max], "degree": 5}``. A
    relative ``path`` is taken relative to ``base_dir`` (the plan file's folder).
    Errors name the field as ``hill.<key>``.
    """
    if not isinstance(spec, dict):
        raise HillError(f"`hill` must be an object, got {type(spec).__name__}")
    kind = spec.get("kind")
    if kind == "paper":
        extra = sorted(set(spec) - {"kind"})
        if extra:
            raise HillError(f"`hill.{extra[0]}` is not a field of the paper hill")
        return PaperHill()
    if kind == "grid":
        allowed = {"kind", "path", "heights", "x", "y", "degree"}
        extra = sorted(set(spec) - allowed)
        if extra:
            raise HillError(
                f"`hill.{extra[0]}` is not a field of a grid hill (allowed: {sorted(allowed)})"
            )
        ranges = {}
        for key in ("x", "y"):
            r = spec.get(key)
            if (
                not isinstance(r, list)
                or len(r) != 2
                or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in r)
            ):
                raise HillError(f"`hill.{key}` must be [min, max], got {r!r}")
            if not (math.isfinite(r[0]) and math.isfinite(r[1]) and r[0] < r[1]):
                raise HillError(f"`hill.{key}` must be finite with min < max, got {r!r}")
            ranges[key] = (float(r[0]), float(r[1]))
        degree = spec.get("degree", 5)
        if degree not in (3, 5) or isinstance(degree, bool):
            raise HillError(f"`hill.degree` must be 3 or 5, got {degree!r}")
        has_path, has_heights = "path" in spec, "heights" in spec
        if has_path == has_heights:
            raise HillError("a grid hill needs exactly one of `hill.path` and `hill.heights`")
        if has_path:
            raw = spec["path"]
            if not isinstance(raw, str) or not raw:
                raise HillError(f"`hill.path` must be a file name, got {raw!r}")
            p = Path(raw)
            if not p.is_absolute() and base_dir is not None:
                p = Path(base_dir) / p
            hill = GridHill.from_npy(p, ranges["x"], ranges["y"], degree=degree)
            hill._source = raw
            return hill
        try:
            z = np.asarray(spec["heights"], dtype=float)
        except (TypeError, ValueError):
            raise HillError("`hill.heights` must be a rectangular array of numbers") from None
        return GridHill(z, ranges["x"], ranges["y"], degree=degree)
    raise HillError(f"`hill.kind` must be one of {list(HILL_KINDS)}, got {kind!r}")
