"""Moving along the power controller's paths by arc length, vectorized over candidates.

The path the power controller (6) traces does not depend on p or alpha: its direction is
always R(theta) g / |g|. Parametrized by arc length s,

    dq/ds = R(theta) g(q) / |g(q)|,

and the time it takes at (p, alpha) is  tau = (1 / alpha) int_0^s |g(q(s'))|^(p - 1) ds'.
So an action of length a is propagated once by arc length (classical RK4, ``substeps``
steps), and alpha for a segment of duration tau is alpha = I / tau with
I = int_0^a |g|^(p - 1) ds accumulated on the way. Replaying (theta, p, alpha, tau) in time
(``convnav.simulate``) ends at the same point.

``steer`` finds the exact action from a node to a target point: Newton on (theta, s) with
the sensitivities of the endpoint from the variational equations (no finite differences).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from convnav.controller import normalized_gradient_jacobian
from convnav.hill import Hill

FloatArray = NDArray[np.float64]
SUBSTEPS = 2


def _direction(hill: Hill, q: FloatArray, c: FloatArray, s: FloatArray) -> tuple[FloatArray,
                                                                                   FloatArray]:
    g = hill.gradient(q)
    n = np.linalg.norm(g, axis=-1)
    u = g / n[..., None]
    d = np.stack([c * u[..., 0] - s * u[..., 1], s * u[..., 0] + c * u[..., 1]], -1)
    return d, n


def propagate(
    hill: Hill, q0: FloatArray, theta: FloatArray, powers: FloatArray, length: FloatArray,
    substeps: int = SUBSTEPS,
) -> tuple[FloatArray, FloatArray]:
    """End points (C, 2) of actions (theta, p) of arc length ``length`` from q0 (C, 2),
    and I = int |g|^(p - 1) ds along each (C, P) for every power column of ``powers``
    (shape (C, P)): alpha = I / tau for a segment of duration tau."""
    q = np.array(q0, dtype=float)
    c, s = np.cos(theta), np.sin(theta)
    h = np.asarray(length, dtype=float) / substeps
    pw = np.asarray(powers, dtype=float)
    integral = np.zeros(pw.shape)
    for _ in range(substeps):
        k1, n1 = _direction(hill, q, c, s)
        k2, n2 = _direction(hill, q + 0.5 * h[..., None] * k1, c, s)
        k3, n3 = _direction(hill, q + 0.5 * h[..., None] * k2, c, s)
        k4, n4 = _direction(hill, q + h[..., None] * k3, c, s)
        e = pw - 1.0
        integral += (h[..., None] / 6.0) * (
            n1[..., None] ** e + 2 * n2[..., None] ** e + 2 * n3[..., None] ** e
            + n4[..., None] ** e
        )
        q = q + (h[..., None] / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return q, integral


@dataclass(frozen=True)
class Steer:
    """Exact actions from nodes to a target: heading theta (B,), arc length (B,), and
    whether Newton converged for each branch (B,)."""

    theta: FloatArray
    length: FloatArray
    ok: NDArray[np.bool_]


def _flow_with_sensitivities(
    hill: Hill, q0: FloatArray, theta: FloatArray, length: FloatArray, substeps: int
) -> tuple[FloatArray, FloatArray]:
    """q(1) of dq/dsigma = L R(theta) g/|g| and d q(1) / d(theta, L), shape (B, 2, 2)."""
    def rhs(z: FloatArray) -> FloatArray:
        q = z[:, 0:2]
        sens = z[:, 2:6].reshape(-1, 2, 2)
        g = hill.gradient(q)
        jg = normalized_gradient_jacobian(g, hill.hessian(q), 1.0)
        c, s = np.cos(theta), np.sin(theta)
        rot = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
        u = g / np.linalg.norm(g, axis=-1, keepdims=True)
        ru = np.einsum("bij,bj->bi", rot, u)
        rpu = np.stack([-ru[:, 1], ru[:, 0]], -1)  # R'(theta) u = R(theta + pi/2) u
        a = length[:, None, None] * (rot @ jg)
        forcing = np.stack([length[:, None] * rpu, ru], -1)  # columns: d/dtheta, d/dL
        dsens = a @ sens + forcing
        return np.concatenate([length[:, None] * ru, dsens.reshape(-1, 4)], axis=1)

    z = np.concatenate([q0, np.zeros((q0.shape[0], 4))], axis=1)
    h = 1.0 / substeps
    for _ in range(substeps):
        k1 = rhs(z)
        k2 = rhs(z + 0.5 * h * k1)
        k3 = rhs(z + 0.5 * h * k2)
        k4 = rhs(z + h * k3)
        z = z + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return z[:, 0:2], z[:, 2:6].reshape(-1, 2, 2)


def steer(
    hill: Hill, nodes: FloatArray, target: FloatArray, *, substeps: int = SUBSTEPS,
    tol: float = 1e-10, iterations: int = 8,
) -> Steer:
    """Actions that take each node (B, 2) exactly to ``target`` (2,), by Newton's method
    from the straight-line guess (heading of the chord, length of the chord)."""
    q0 = np.asarray(nodes, dtype=float)
    chord = np.asarray(target, dtype=float) - q0
    g = hill.gradient(q0)
    theta = np.arctan2(chord[:, 1], chord[:, 0]) - np.arctan2(g[:, 1], g[:, 0])
    length = np.linalg.norm(chord, axis=1)
    ok = np.zeros(q0.shape[0], dtype=bool)
    for _ in range(iterations):
        end, sens = _flow_with_sensitivities(hill, q0, theta, length, substeps)
        res = end - target
        ok = np.linalg.norm(res, axis=1) < tol
        if ok.all():
            break
        det = sens[:, 0, 0] * sens[:, 1, 1] - sens[:, 0, 1] * sens[:, 1, 0]
        safe = np.where(np.abs(det) > 1e-14, det, 1.0)
        dth = (sens[:, 1, 1] * res[:, 0] - sens[:, 0, 1] * res[:, 1]) / safe
        dl = (-sens[:, 1, 0] * res[:, 0] + sens[:, 0, 0] * res[:, 1]) / safe
        theta = np.where(ok, theta, theta - dth)
        length = np.where(ok, length, np.maximum(length - dl, 1e-12))
    end, _ = _flow_with_sensitivities(hill, q0, theta, length, substeps)
    ok = np.linalg.norm(end - target, axis=1) < max(tol, 1e-9)
    return Steer(np.angle(np.exp(1j * theta)), length, ok)
