"""The power controller, eq. (6), and its exact Jacobian.

    f(q; theta, p, alpha) = alpha R(theta) g / |g|^p,    g = grad h(q),

with R(theta) the counter-clockwise rotation [[cos, -sin], [sin, cos]]. p = 1 is the
constant-speed controller (5): speed alpha. In general the speed is alpha |g|^(1 - p).

Writing G = g / |g|^p (eq. 7), its Jacobian is

    dG/dq = |g|^-p (I - p g g^T / |g|^2) H,

so df/dq = alpha R(theta) dG/dq. Shapes: q (..., 2); theta, p, alpha broadcast to (...).

Conversion between a velocity v at q and the controller's (theta, alpha) for a given p
(PLAN_FORMAT.md): theta = angle(v) - angle(g), alpha = |v| / |g|^(1 - p).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from convnav.errors import InvalidParameterError, check_number
from convnav.formulas import rotate
from convnav.hill import Hill

FloatArray = NDArray[np.float64]


def rotation(theta: ArrayLike) -> FloatArray:
    """R(theta), shape (..., 2, 2)."""
    t = np.asarray(theta, dtype=float)
    c, s = np.cos(t), np.sin(t)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def field_from_gradient(
    g: ArrayLike, theta: ArrayLike, p: ArrayLike, alpha: ArrayLike
) -> FloatArray:
    """f = alpha R(theta) g / |g|^p given the gradient g (..., 2) directly; shape (..., 2)."""
    ga = np.asarray(g, dtype=float)
    t = np.asarray(theta, dtype=float)
    scale = np.asarray(alpha, dtype=float) * np.sum(ga * ga, axis=-1) ** (
        -0.5 * np.asarray(p, dtype=float)
    )
    c, s = np.cos(t), np.sin(t)
    out = np.empty(np.broadcast_shapes(ga.shape, (*np.shape(scale), 2), (*t.shape, 2)))
    x, y = rotate(c, s, ga[..., 0], ga[..., 1])
    out[..., 0] = scale * x
    out[..., 1] = scale * y
    return out


def power_field(
    hill: Hill, q: ArrayLike, theta: ArrayLike, p: ArrayLike, alpha: ArrayLike
) -> FloatArray:
    """The power controller's velocity, eq. (6), at q; shape (..., 2) in plan units / s."""
    return field_from_gradient(hill.gradient(q), theta, p, alpha)


def normalized_gradient_jacobian(g: ArrayLike, hess: ArrayLike, p: ArrayLike) -> FloatArray:
    """dG/dq for G = g / |g|^p, from g (..., 2) and H (..., 2, 2); shape (..., 2, 2)."""
    ga = np.asarray(g, dtype=float)
    ha = np.asarray(hess, dtype=float)
    pa = np.asarray(p, dtype=float)
    s = np.sum(ga * ga, axis=-1)
    proj = np.eye(2) - (pa / s)[..., None, None] * ga[..., :, None] * ga[..., None, :]
    return (s ** (-0.5 * pa))[..., None, None] * (proj @ ha)


def field_jacobian(
    hill: Hill, q: ArrayLike, theta: ArrayLike, p: ArrayLike, alpha: ArrayLike
) -> FloatArray:
    """df/dq of the power controller at q, exact; shape (..., 2, 2) in 1 / s."""
    jg = normalized_gradient_jacobian(hill.gradient(q), hill.hessian(q), p)
    return np.asarray(alpha, dtype=float)[..., None, None] * (rotation(theta) @ jg)


def speed(hill: Hill, q: ArrayLike, p: ArrayLike, alpha: ArrayLike) -> FloatArray:
    """|f| = alpha |g|^(1 - p), shape (...)."""
    g = hill.gradient(q)
    return np.asarray(alpha, dtype=float) * np.linalg.norm(g, axis=-1) ** (
        1.0 - np.asarray(p, dtype=float)
    )


def action_from_velocity(
    hill: Hill, q: ArrayLike, v: ArrayLike, p: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """(theta, alpha) that make the controller with power p move with velocity v at q.

    theta = angle(v) - angle(g), wrapped to (-pi, pi]; alpha = |v| / |g|^(1 - p).
    A zero velocity gives alpha = 0 and theta = 0.
    """
    g = hill.gradient(q)
    va = np.asarray(v, dtype=float)
    ang = np.arctan2(va[..., 1], va[..., 0]) - np.arctan2(g[..., 1], g[..., 0])
    theta = np.angle(np.exp(1j * ang))
    vn = np.linalg.norm(va, axis=-1)
    theta = np.where(vn > 0.0, theta, 0.0)
    alpha = vn / np.linalg.norm(g, axis=-1) ** (1.0 - np.asarray(p, dtype=float))
    return np.asarray(theta, dtype=float), np.asarray(alpha, dtype=float)


def velocity_from_action(
    hill: Hill, q: ArrayLike, theta: ArrayLike, p: ArrayLike, alpha: ArrayLike
) -> FloatArray:
    """The velocity (..., 2) that (theta, p, alpha) gives at q; the inverse of the above."""
    return power_field(hill, q, theta, p, alpha)


MAX_POWER = 10.0  # |grad h|^-p beyond this spans more than 1e10 on a 10 % slope


def _check_power(name: str, p: float) -> None:
    if abs(p) > MAX_POWER:
        raise InvalidParameterError(
            f"`{name}` must be in [-{MAX_POWER:g}, {MAX_POWER:g}], got {p:g}")


def power_bounds(p_min: float, p_max: float, p_fixed: float | None) -> tuple[float, float]:
    """The bounds (lower, upper) on p that a planner's options ``p_min``, ``p_max`` and
    ``p_fixed`` stand for: (p_fixed, p_fixed) when p is fixed, else (p_min, p_max).
    Raises InvalidParameterError naming the field for a non-finite value or p_min > p_max."""
    if p_fixed is not None:
        v = check_number("p_fixed", p_fixed)
        _check_power("p_fixed", v)
        return (v, v)
    lo, hi = check_number("p_min", p_min), check_number("p_max", p_max)
    _check_power("p_min", lo)
    _check_power("p_max", hi)
    if lo > hi:
        raise InvalidParameterError(
            f"`p_min` must be <= `p_max`, got p_min = {p_min}, p_max = {p_max}")
    return (lo, hi)


def clip_power(p: float, bounds: tuple[float, float]) -> float:
    """p clipped into bounds (lower, upper)."""
    return min(max(p, bounds[0]), bounds[1])
