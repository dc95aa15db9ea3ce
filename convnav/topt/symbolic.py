"""CasADi expressions for T-OPT: the hill, the controller, RK4 shooting, divergence.

One symbolic definition serves all three backends: IPOPT differentiates it itself; SLSQP
and SCP call the CasADi functions built here for exact gradients and Jacobians. Nothing is
differentiated numerically.

Velocity form (see ``convnav.divergence``): at waypoint i with g_i = grad h(q_i),

    W_i = M(v_i, g_i) (I / |g_i|^2 - p_i g_i g_i^T / |g_i|^4) H(q_i),

and during segment i the controller's field anywhere is

    f(q) = M(v_i, g_i) g(q) |g(q)|^(-p_i) / |g_i|^(2 - p_i),

which equals v_i at q_i.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from convnav.errors import InvalidParameterError
from convnav.hill import GridHill, Hill, PaperHill

Sym = Any  # casadi.SX


def symbolic_height(hill: Hill) -> Callable[[Sym], Sym]:
    """h as a CasADi expression of q (2,), for the hills convnav knows symbolically."""
    if isinstance(hill, PaperHill):
        return lambda q: 3.0 * q[1] + ca.sin(q[0] + q[0] * q[1])
    if isinstance(hill, GridHill):
        d = hill.domain
        ny, nx = hill.shape
        xs = np.linspace(d.x_min, d.x_max, nx)
        ys = np.linspace(d.y_min, d.y_max, ny)
        deg = hill._degree
        f = ca.interpolant("h", "bspline", [xs, ys], hill.heights.T.ravel(order="F"),
                           {"degree": [deg, deg]})
        return lambda q: f(q)
    custom = getattr(hill, "casadi_height", None)
    if callable(custom):
        return lambda q: custom(q)
    raise InvalidParameterError(
        f"T-OPT needs a hill it can differentiate symbolically (paper, grid, or one with a "
        f"`casadi_height(q)` method); got {type(hill).__name__}"
    )


class HillFunctions:
    """CasADi functions of one hill: gradient and Hessian at a point."""

    def __init__(self, hill: Hill) -> None:
        q = ca.SX.sym("q", 2)
        h = symbolic_height(hill)(q)
        g = ca.gradient(h, q)
        hs = ca.jacobian(g, q)
        self.grad = ca.Function("grad_h", [q], [g])
        self.grad_hess = ca.Function("grad_hess_h", [q], [g, hs])


def m_matrix(v: Sym, g: Sym) -> Sym:
    """M(v, g) = [[v.g, -(g x v)], [g x v, v.g]] = |v| |g| R(theta)."""
    dot = v[0] * g[0] + v[1] * g[1]
    crs = g[0] * v[1] - g[1] * v[0]
    return ca.vertcat(ca.horzcat(dot, -crs), ca.horzcat(crs, dot))


def velocity_jacobian(fun: HillFunctions, q: Sym, v: Sym, p: Sym) -> Sym:
    """W(q, v, p) = df/dq of the controller whose velocity at q is v (2 x 2)."""
    g, hs = fun.grad_hess(q)
    s = ca.dot(g, g)
    n = ca.SX.eye(2) / s - p * (g @ g.T) / s**2
    return m_matrix(v, g) @ n @ hs


def sym_entries(w: Sym) -> tuple[Sym, Sym, Sym]:
    """(a, b, c) of F = (W + W^T) / 2."""
    return w[0, 0], w[1, 1], 0.5 * (w[0, 1] + w[1, 0])


def segment_flow(
    fun: HillFunctions, q: Sym, v: Sym, p: Sym, dt: float, substeps: int
) -> Sym:
    """q(dt) under segment i's controller from q, by ``substeps`` classical RK4 steps."""
    g0 = fun.grad(q)
    m = m_matrix(v, g0) / ca.dot(g0, g0) ** (1.0 - 0.5 * p)

    def f(z: Sym) -> Sym:
        g = fun.grad(z)
        return m @ g * ca.dot(g, g) ** (-0.5 * p)

    h = dt / substeps
    z = q
    for _ in range(substeps):
        k1 = f(z)
        k2 = f(z + 0.5 * h * k1)
        k3 = f(z + 0.5 * h * k2)
        k4 = f(z + h * k3)
        z = z + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return z
