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


def as_points(q: ArrayLike) -> FloatArray:
    """q as a float array of points (..., 2); HillError for another shape."""
    a = np.asarray(q, dtype=float)
    if a.ndim == 0 or a.shape[-1] != 2:
        raise HillError(f"points must have shape (..., 2), got {a.shape}")
    return a


def sym3(
    fxxx: FloatArray, fxxy: FloatArray, fxyy: FloatArray, fyyy: FloatArray
) -> FloatArray:
    """The symmetric third-derivative tensor (..., 2, 2, 2) from its four entries."""
    t = np.empty((*fxxx.shape, 2, 2, 2))
    t[..., 0, 0, 0] = fxxx
    t[..., 0, 0, 1] = t[..., 0, 1, 0] = t[..., 1, 0, 0] = fxxy
    t[..., 0, 1, 1] = t[..., 1, 0, 1] = t[..., 1, 1, 0] = fxyy
    t[..., 1, 1, 1] = fyyy
    return t


def sym2(fxx: FloatArray, fxy: FloatArray, fyy: FloatArray) -> FloatArray:
    """The symmetric Hessian (..., 2, 2) from its three entries."""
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
    power controller is defined everywhere on it: it has no flat ground
    (``convnav.flat``). The formula is analytic, so queries outside the domain (particles
    that wander off) are still answered exactly.
    """

    has_flat_ground = False

    @property
    def domain(self) -> Domain:
        """The paper's map [-2, 2] x [0, 2.5]."""
        return PAPER_DOMAIN

    def height(self, q: ArrayLike) -> FloatArray:
        """h(q), shape (...)."""
        a = as_points(q)
        x, y = a[..., 0], a[..., 1]
        return np.asarray(3.0 * y + np.sin(x + x * y), dtype=float)

    def gradient(self, q: ArrayLike) -> FloatArray:
        """grad h(q), shape (..., 2)."""
        a = as_points(q)
        x, y = a[..., 0], a[..., 1]
        c = np.cos(x * (1.0 + y))
        out = np.empty(a.shape)
        out[..., 0] = c * (1.0 + y)
        out[..., 1] = 3.0 + c * x
        return out

    def hessian(self, q: ArrayLike) -> FloatArray:
        """The Hessian of h at q, shape (..., 2, 2)."""
        a = as_points(q)
        x, y = a[..., 0], a[..., 1]
        u = x * (1.0 + y)
        s, c = np.sin(u), np.cos(u)
        return sym2(-s * (1.0 + y) ** 2, -s * x * (1.0 + y) + c, -s * x**2)

    def third_derivatives(self, q: ArrayLike) -> FloatArray:
        """d^3 h / dq_i dq_j dq_k at q, shape (..., 2, 2, 2)."""
        a = as_points(q)
        x, y = a[..., 0], a[..., 1]
        u = x * (1.0 + y)
        s, c = np.sin(u), np.cos(u)
        yp = 1.0 + y
        return sym3(
            -c * yp**3,
            -c * x * yp**2 - 2.0 * s * yp,
            -c * x**2 * yp - 2.0 * s * x,
            -c * x**3,
        )

    def derivative_bounds(self, lo: ArrayLike, hi: ArrayLike
                          ) -> tuple[FloatArray, FloatArray]:
        """Bounds over boxes [lo, hi] (..., 2) on ||H|| (...) and on ||dH/dx||, ||dH/dy||
        (..., 2) (Frobenius), in closed form: every entry of H and T is sin u or cos u,
        u = x (1 + y), times a polynomial in x and 1 + y, bounded by the sup of |sin| and
        |cos| on the box's range of u and the polynomials' sup on the box
        (``convnav.pathcheck``)."""
        lo_, hi_ = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
        x_max = np.maximum(np.abs(lo_[..., 0]), np.abs(hi_[..., 0]))
        y_max = np.maximum(np.abs(1.0 + lo_[..., 1]), np.abs(1.0 + hi_[..., 1]))
        u = np.stack([a * (1.0 + b) for a in (lo_[..., 0], hi_[..., 0])
                      for b in (lo_[..., 1], hi_[..., 1])])
        u0, u1 = u.min(axis=0), u.max(axis=0)
        s, c = _sup_abs(np.sin, u0, u1, 0.5 * math.pi), _sup_abs(np.cos, u0, u1, 0.0)
        hxx, hxy, hyy = s * y_max**2, s * x_max * y_max + c, s * x_max**2
        txxx, txxy = c * y_max**3, c * x_max * y_max**2 + 2 * s * y_max
        txyy, tyyy = c * x_max**2 * y_max + 2 * s * x_max, c * x_max**3
        return (np.sqrt(hxx**2 + 2 * hxy**2 + hyy**2),
                np.stack([np.sqrt(txxx**2 + 2 * txxy**2 + txyy**2),
                          np.sqrt(txxy**2 + 2 * txyy**2 + tyyy**2)], axis=-1))

    def spec(self) -> dict[str, Any]:
        """The plan file's hill object: {"kind": "paper"}."""
        return {"kind": "paper"}


def _sup_abs(f: Any, a: FloatArray, b: FloatArray, peak: float) -> FloatArray:
    """sup |f| on [a, b] (elementwise) for f = sin (peak pi / 2) or cos (peak 0): 1 where a
    peak (peak + k pi) lies inside, else the larger end."""
    k = np.ceil((a - peak) / math.pi)
    inside = peak + k * math.pi <= b
    return np.where(inside, 1.0, np.maximum(np.abs(f(a)), np.abs(f(b))))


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


HILL_KINDS = ("paper", "grid", "dem")


def hill_from_spec(spec: dict[str, Any], base_dir: str | Path | None = None) -> Hill:
    """Build the hill that a plan file's ``hill`` object describes.

    Kinds: ``{"kind": "paper"}`` (eq. 24), ``{"kind": "grid", "path": "heights.npy" |
    "heights": [[...], ...], "x": [x_min, x_max], "y": [y_min, y_max], "degree": 5,
    "sha256": ...}`` and ``{"kind": "dem", ...}`` (a DEM in metres, ``convnav.dem``). A
    relative ``path`` is taken relative to ``base_dir`` (the plan file's folder); a hill
    built from a file records its absolute path and the digest of its heights, which is
    checked when the spec carries one. Errors name the field as ``hill.<key>``.
    """
    if not isinstance(spec, dict):
        raise HillError(f"`hill` must be an object, got {type(spec).__name__}")
    kind = spec.get("kind")
    if kind == "paper":
        extra = sorted(set(spec) - {"kind"})
        if extra:
            raise HillError(f"`hill.{extra[0]}` is not a field of the paper hill")
        return PaperHill()
    if kind == "dem":
        from convnav.dem import dem_from_spec

        return dem_from_spec(spec, base_dir)
    if kind == "grid":
        return _grid_from_spec(spec, base_dir)
    raise HillError(f"`hill.kind` must be one of {list(HILL_KINDS)}, got {kind!r}")


def _grid_from_spec(spec: dict[str, Any], base_dir: str | Path | None) -> Hill:
    from convnav.dem import heights_digest
    from convnav.grid_hill import GridHill

    allowed = {"kind", "path", "heights", "x", "y", "degree", "sha256"}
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
    if isinstance(degree, bool) or not isinstance(degree, int) or degree not in (3, 5):
        raise HillError(f"`hill.degree` must be the integer 3 or 5, got {degree!r}")
    has_path, has_heights = "path" in spec, "heights" in spec
    if has_path == has_heights:
        raise HillError("a grid hill needs exactly one of `hill.path` and `hill.heights`")
    if has_path:
        raw = spec["path"]
        if not isinstance(raw, str) or not raw:
            raise HillError(f"`hill.path` must be a file name, got {raw!r}")
        p = Path(raw).expanduser()
        if not p.is_absolute() and base_dir is not None:
            p = Path(base_dir) / p
        hill = GridHill.from_npy(p.absolute(), ranges["x"], ranges["y"], degree=degree)
    else:
        try:
            z = np.asarray(spec["heights"], dtype=float)
        except (TypeError, ValueError):
            raise HillError("`hill.heights` must be a rectangular array of numbers") from None
        hill = GridHill(z, ranges["x"], ranges["y"], degree=degree)
    want = spec.get("sha256")
    if want is not None and want != heights_digest(hill.heights):
        raise HillError(f"`hill.sha256`: the grid {spec.get('path', '(inline)')} holds other "
                        "heights than the plan was made on")
    return hill
