"""Divergence metrics D_a and D_m of the power controller, in closed form, with exact gradients.

For a vector field f with Jacobian W = df/dq, F = (W + W^T) / 2 (eq. 1) is 2 x 2 and
symmetric with entries a = F00, b = F11, c = F01 (eq. 8). Its eigenvalues are (eq. 9)

    lambda_{1,2} = (a + b)/2 +- sqrt(((a - b)/2)^2 + c^2),

so the average divergence is D_a = lambda_avg = (a + b)/2 = div f / 2 and the maximal
divergence is D_m = lambda_max (sec. 2.1). Both are in 1 / s.

Two parametrizations of the controller at a point are supported:

* heading form (x, y, theta, p) at fixed alpha: W = alpha R(theta) dG/dq;
* velocity form (x, y, vx, vy, p), T-OPT's decision variables (sec. 2.4): the waypoint
  velocity v fixes theta = angle(v) - angle(g) and alpha = |v| / |g|^(1 - p), and then

      W = M(v, g) (I / |g|^2 - p g g^T / |g|^4) H,
      M(v, g) = [[v.g, -(g x v)], [g x v, v.g]] = |v| |g| R(theta),

  which is polynomial in v, hence smooth even at v = 0.

Gradients are exact (chain rule through g, H and the third derivatives T of the hill); no
finite differences. Where the two eigenvalues coincide D_m is not differentiable; the
gradient returned there is that of D_a, a valid subgradient.

Lemma 2 (eqs. 13-15): with W = alpha R(theta) J, the trace part of F rotates with theta
while the spread d = sqrt((J00 - J11)^2 + (J01 + J10)^2) does not, so

    D_m(theta) = alpha (e cos theta + g' sin theta + d) / 2,  e = tr J,  g' = J01 - J10,

and a heading with D_m < 0 exists iff e^2 + g'^2 - d^2 = 4 det J > 0, i.e. iff
det(H) (p - 1) < 0 (eq. 15), since det J = |g|^(-2p) (1 - p) det H.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from convnav.controller import normalized_gradient_jacobian, rotation
from convnav.formulas import divergences, symmetric_entries
from convnav.hill import Hill

FloatArray = NDArray[np.float64]

VELOCITY_VARIABLES = ("x", "y", "vx", "vy", "p")
HEADING_VARIABLES = ("x", "y", "theta", "p")


@dataclass(frozen=True)
class Divergence:
    """D_a and D_m (shape (...)) and, when asked, their gradients (shape (..., n_vars))."""

    average: FloatArray
    maximum: FloatArray
    grad_average: FloatArray | None = None
    grad_maximum: FloatArray | None = None
    variables: tuple[str, ...] = ()


def metrics_from_jacobian(jac: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """(D_a, D_m) of a field whose Jacobian is ``jac`` (..., 2, 2), eqs. (8)-(9)."""
    w = np.asarray(jac, dtype=float)
    avg, mx = divergences(w[..., 0, 0], w[..., 0, 1], w[..., 1, 0], w[..., 1, 1])
    return np.asarray(avg, dtype=float), np.asarray(mx, dtype=float)


def _metrics_with_gradients(w: FloatArray, dw: FloatArray) -> tuple[FloatArray, ...]:
    """D_a, D_m and gradients from W (..., 2, 2) and dW (..., n, 2, 2)."""
    a, b, c = symmetric_entries(w[..., 0, 0], w[..., 0, 1], w[..., 1, 0], w[..., 1, 1])
    da, db, dc = symmetric_entries(dw[..., 0, 0], dw[..., 0, 1], dw[..., 1, 0], dw[..., 1, 1])
    avg, mx = divergences(w[..., 0, 0], w[..., 0, 1], w[..., 1, 0], w[..., 1, 1])
    half = 0.5 * (a - b)
    r = np.hypot(half, c)  # the spread D_m - D_a, for its gradient
    grad_avg = 0.5 * (da + db)
    safe = np.where(r > 0.0, r, 1.0)
    grad_spread = (half[..., None] * 0.5 * (da - db) + c[..., None] * dc) / safe[..., None]
    grad_spread = np.where((r > 0.0)[..., None], grad_spread, 0.0)
    return avg, mx, grad_avg, grad_avg + grad_spread


def _cross(g: FloatArray, v: FloatArray) -> FloatArray:
    return np.asarray(g[..., 0] * v[..., 1] - g[..., 1] * v[..., 0], dtype=float)


def _mat(m00: ArrayLike, m01: ArrayLike, m10: ArrayLike, m11: ArrayLike) -> FloatArray:
    return np.stack([np.stack([m00, m01], -1), np.stack([m10, m11], -1)], -2)


def velocity_jacobian(
    hill: Hill, q: ArrayLike, v: ArrayLike, p: ArrayLike, *, with_gradient: bool = False
) -> tuple[FloatArray, FloatArray | None]:
    """W = df/dq in the velocity form, and optionally dW/dz for z = (x, y, vx, vy, p).

    Shapes: q, v (..., 2); p (...). Returns W (..., 2, 2) and dW (..., 5, 2, 2) or None.
    """
    qa = np.asarray(q, dtype=float)
    va = np.asarray(v, dtype=float)
    pa = np.asarray(p, dtype=float)
    shape = np.broadcast_shapes(qa.shape[:-1], va.shape[:-1], pa.shape)
    qa = np.broadcast_to(qa, (*shape, 2))
    va = np.broadcast_to(va, (*shape, 2))
    pa = np.broadcast_to(pa, shape)
    g = hill.gradient(qa)
    hs = hill.hessian(qa)
    s = np.sum(g * g, axis=-1)
    dot = np.sum(va * g, axis=-1)
    crs = _cross(g, va)
    m = _mat(dot, -crs, crs, dot)
    ggt = g[..., :, None] * g[..., None, :]
    eye = np.eye(2)
    n = eye / s[..., None, None] - (pa / s**2)[..., None, None] * ggt
    nh = n @ hs
    w = m @ nh
    if not with_gradient:
        return w, None
    dw = np.empty((*shape, 5, 2, 2))
    gx, gy = g[..., 0], g[..., 1]
    vx, vy = va[..., 0], va[..., 1]
    m_gx = _mat(vx, -vy, vy, vx)
    m_gy = _mat(vy, vx, -vx, vy)
    t = hill.third_derivatives(qa)
    for k in range(2):
        hk = hs[..., :, k]
        dm = m_gx * hk[..., 0, None, None] + m_gy * hk[..., 1, None, None]
        ds = 2.0 * np.sum(g * hk, axis=-1)
        dggt = hk[..., :, None] * g[..., None, :] + g[..., :, None] * hk[..., None, :]
        dn = (
            -eye * (ds / s**2)[..., None, None]
            - (pa / s**2)[..., None, None] * dggt
            + (2.0 * pa * ds / s**3)[..., None, None] * ggt
        )
        dw[..., k, :, :] = dm @ nh + m @ (dn @ hs) + m @ (n @ t[..., :, :, k])
    dw[..., 2, :, :] = _mat(gx, gy, -gy, gx) @ nh
    dw[..., 3, :, :] = _mat(gy, -gx, gx, gy) @ nh
    dw[..., 4, :, :] = m @ ((-ggt / (s**2)[..., None, None]) @ hs)
    return w, dw


def heading_jacobian(
    hill: Hill,
    q: ArrayLike,
    theta: ArrayLike,
    p: ArrayLike,
    alpha: ArrayLike,
    *,
    with_gradient: bool = False,
) -> tuple[FloatArray, FloatArray | None]:
    """W = alpha R(theta) dG/dq, and optionally dW/dz for z = (x, y, theta, p) at fixed alpha.

    Shapes: q (..., 2); theta, p, alpha (...). Returns W (..., 2, 2), dW (..., 4, 2, 2).
    """
    qa = np.asarray(q, dtype=float)
    shape = np.broadcast_shapes(qa.shape[:-1], np.shape(theta), np.shape(p), np.shape(alpha))
    qa = np.broadcast_to(qa, (*shape, 2))
    ta = np.broadcast_to(np.asarray(theta, dtype=float), shape)
    pa = np.broadcast_to(np.asarray(p, dtype=float), shape)
    al = np.broadcast_to(np.asarray(alpha, dtype=float), shape)[..., None, None]
    g = hill.gradient(qa)
    hs = hill.hessian(qa)
    rot = rotation(ta)
    jg = normalized_gradient_jacobian(g, hs, pa)
    w = al * (rot @ jg)
    if not with_gradient:
        return w, None
    dw = np.empty((*shape, 4, 2, 2))
    t = hill.third_derivatives(qa)
    s = np.sum(g * g, axis=-1)
    ggt = g[..., :, None] * g[..., None, :]
    eye = np.eye(2)
    proj = eye - (pa / s)[..., None, None] * ggt
    scale = s ** (-0.5 * pa)
    for k in range(2):
        hk = hs[..., :, k]
        gh = np.sum(g * hk, axis=-1)
        dscale = -pa * s ** (-0.5 * pa - 1.0) * gh
        dggt = hk[..., :, None] * g[..., None, :] + g[..., :, None] * hk[..., None, :]
        dproj = -pa[..., None, None] * (dggt / s[..., None, None]
                                        - ggt * (2.0 * gh / s**2)[..., None, None])
        dj = dscale[..., None, None] * (proj @ hs) + scale[..., None, None] * (
            dproj @ hs + proj @ t[..., :, :, k]
        )
        dw[..., k, :, :] = al * (rot @ dj)
    dw[..., 2, :, :] = al * (rotation(ta + 0.5 * np.pi) @ jg)
    djp = -0.5 * np.log(s)[..., None, None] * jg + scale[..., None, None] * (
        (-ggt / s[..., None, None]) @ hs
    )
    dw[..., 3, :, :] = al * (rot @ djp)
    return w, dw


def divergence_velocity(
    hill: Hill, q: ArrayLike, v: ArrayLike, p: ArrayLike, *, with_gradient: bool = False
) -> Divergence:
    """D_a and D_m at waypoints in T-OPT's variables; gradients over (x, y, vx, vy, p)."""
    w, dw = velocity_jacobian(hill, q, v, p, with_gradient=with_gradient)
    if dw is None:
        avg, mx = metrics_from_jacobian(w)
        return Divergence(avg, mx)
    avg, mx, gavg, gmx = _metrics_with_gradients(w, dw)
    return Divergence(avg, mx, gavg, gmx, VELOCITY_VARIABLES)


def divergence_heading(
    hill: Hill,
    q: ArrayLike,
    theta: ArrayLike,
    p: ArrayLike,
    alpha: ArrayLike,
    *,
    with_gradient: bool = False,
) -> Divergence:
    """D_a and D_m of the controller (theta, p, alpha) at q; gradients over (x, y, theta, p)."""
    w, dw = heading_jacobian(hill, q, theta, p, alpha, with_gradient=with_gradient)
    if dw is None:
        avg, mx = metrics_from_jacobian(w)
        return Divergence(avg, mx)
    avg, mx, gavg, gmx = _metrics_with_gradients(w, dw)
    return Divergence(avg, mx, gavg, gmx, HEADING_VARIABLES)


def strict_contraction_possible(hill: Hill, q: ArrayLike, p: ArrayLike) -> NDArray[np.bool_]:
    """Lemma 2's condition (15): (h_xx h_yy - h_xy^2)(p - 1) < 0, shape (...)."""
    hs = hill.hessian(q)
    det = hs[..., 0, 0] * hs[..., 1, 1] - hs[..., 0, 1] ** 2
    return np.asarray(det * (np.asarray(p, dtype=float) - 1.0) < 0.0)


@dataclass(frozen=True)
class HeadingInterval:
    """Headings theta (relative to the gradient) with D_m < 0: |wrap(theta - center)| < half_width.

    ``exists`` is False where no such heading exists (then half_width is 0). ``center`` is
    phi + pi with phi = atan2(g', e) the heading of largest D_m (eq. 13).
    """

    center: FloatArray
    half_width: FloatArray
    exists: NDArray[np.bool_]

    def contains(self, theta: ArrayLike) -> NDArray[np.bool_]:
        """True where D_m(theta) < 0, i.e. theta lies strictly inside the interval."""
        d = np.angle(np.exp(1j * (np.asarray(theta, dtype=float) - self.center)))
        return np.asarray(self.exists & (np.abs(d) < self.half_width))


def contracting_headings(hill: Hill, q: ArrayLike, p: ArrayLike) -> HeadingInterval:
    """The open interval of headings with D_m < 0 at q for power p (eq. 13), any alpha > 0."""
    jg = normalized_gradient_jacobian(hill.gradient(q), hill.hessian(q), p)
    e = jg[..., 0, 0] + jg[..., 1, 1]
    gp = jg[..., 0, 1] - jg[..., 1, 0]
    d = np.hypot(jg[..., 0, 0] - jg[..., 1, 1], jg[..., 0, 1] + jg[..., 1, 0])
    rho = np.hypot(e, gp)
    phi = np.arctan2(gp, e)
    exists = rho > d
    ratio = np.where(exists, d / np.where(rho > 0.0, rho, 1.0), 1.0)
    half = np.where(exists, np.arccos(np.clip(ratio, -1.0, 1.0)), 0.0)
    center = np.angle(np.exp(1j * (phi + np.pi)))
    return HeadingInterval(np.asarray(center), np.asarray(half), np.asarray(exists))
