"""Formulas written once for numpy arrays and CasADi expressions alike.

Every function here uses only +, -, *, / and ** on its arguments, so the same code
evaluates numpy arrays (elementwise, with broadcasting) and CasADi SX expressions. The
reference numpy path and the compiled CasADi paths (T-OPT's NLP, the RRT inner loop)
therefore share one formula each and cannot drift apart.

Notation: W = df/dq is the 2 x 2 Jacobian of a vector field, F = (W + W^T) / 2 its
symmetric part with entries a = F00, b = F11, c = F01 (paper eq. 8).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

Expr = Any  # a numpy array, a float or a casadi expression


def symmetric_entries(w00: Expr, w01: Expr, w10: Expr, w11: Expr) -> tuple[Expr, Expr, Expr]:
    """(a, b, c) of F = (W + W^T) / 2 from the entries of W."""
    return w00, w11, 0.5 * (w01 + w10)


def divergences(w00: Expr, w01: Expr, w10: Expr, w11: Expr) -> tuple[Expr, Expr]:
    """(D_a, D_m) [1/s] of a field with Jacobian entries W_ij, eqs. (8)-(9):
    D_a = (a + b) / 2, D_m = D_a + sqrt(((a - b) / 2)^2 + c^2)."""
    a, b, c = symmetric_entries(w00, w01, w10, w11)
    average = 0.5 * (a + b)
    return average, average + ((0.5 * (a - b)) ** 2 + c * c) ** 0.5


def rotate(cos_t: Expr, sin_t: Expr, x: Expr, y: Expr) -> tuple[Expr, Expr]:
    """R(theta) (x, y) with R the counter-clockwise rotation, given cos and sin of theta."""
    return cos_t * x - sin_t * y, sin_t * x + cos_t * y


Rhs = Callable[[Expr], tuple[Expr, Expr]]


def rk4(f: Rhs, z: Expr, h: Expr, steps: int) -> tuple[Expr, Expr]:
    """``steps`` classical RK4 steps of size h of dz/dt = f(z)[0], with the quadrature
    I = int f(z)[1] dt accumulated on the way (Simpson's weights per step, as RK4).

    ``f(z)`` returns (dz/dt, dI/dt); return 0 as dI/dt when nothing is integrated.
    ``h`` broadcasts against both (e.g. shape (C, 1) for C states of shape (C, 2)).
    Returns (z(steps h), I)."""
    integral: Expr = 0.0
    for _ in range(steps):
        z, step_integral, _ = rk4_step(f, z, h)
        integral = integral + step_integral
    return z, integral


def rk4_step(f: Rhs, z: Expr, h: Expr) -> tuple[Expr, Expr, Expr]:
    """One step of ``rk4``: (the new z, I over the step, the step's k4). k4 against the
    field at the new z gives the embedded third-order pair's error estimate,
    (h/6) |k4 - f(z_next)|."""
    k1, i1 = f(z)
    k2, i2 = f(z + 0.5 * h * k1)
    k3, i3 = f(z + 0.5 * h * k2)
    k4, i4 = f(z + h * k3)
    return (z + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4),
            (h / 6.0) * (i1 + 2.0 * i2 + 2.0 * i3 + i4), k4)
