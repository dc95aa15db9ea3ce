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

from convnav.controller import normalized_gradient_jacobian, rotation
from convnav.formulas import rk4, rotate
from convnav.hill import Hill

FloatArray = NDArray[np.float64]
SUBSTEPS = 2


def propagate(
    hill: Hill, q0: FloatArray, theta: FloatArray, powers: FloatArray, length: FloatArray,
    substeps: int = SUBSTEPS,
) -> tuple[FloatArray, FloatArray]:
    """End points (C, 2) of actions (theta, p) of arc length ``length`` from q0 (C, 2),
    and I = int |g|^(p - 1) ds along each (C, P) for every power column of ``powers``
    (shape (C, P)): alpha = I / tau for a segment of duration tau."""
    c, s = np.cos(theta), np.sin(theta)
    exponent = np.asarray(powers, dtype=float) - 1.0

    def f(q: FloatArray) -> tuple[FloatArray, FloatArray]:
        g = hill.gradient(q)
        n = np.linalg.norm(g, axis=-1)
        x, y = rotate(c, s, g[..., 0] / n, g[..., 1] / n)
        return np.stack([x, y], -1), n[..., None] ** exponent

    h = np.asarray(length, dtype=float)[..., None] / substeps
    end, integral = rk4(f, np.array(q0, dtype=float), h, substeps)
    return end, np.broadcast_to(integral, exponent.shape).copy()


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
    def rhs(z: FloatArray) -> tuple[FloatArray, float]:
        q = z[:, 0:2]
        sens = z[:, 2:6].reshape(-1, 2, 2)
        g = hill.gradient(q)
        jg = normalized_gradient_jacobian(g, hill.hessian(q), 1.0)
        rot = rotation(theta)
        u = g / np.linalg.norm(g, axis=-1, keepdims=True)
        ru = np.einsum("bij,bj->bi", rot, u)
        rpu = np.stack([-ru[:, 1], ru[:, 0]], -1)  # R'(theta) u = R(theta + pi/2) u
        a = length[:, None, None] * (rot @ jg)
        forcing = np.stack([length[:, None] * rpu, ru], -1)  # columns: d/dtheta, d/dL
        dsens = a @ sens + forcing
        return np.concatenate([length[:, None] * ru, dsens.reshape(-1, 4)], axis=1), 0.0

    z0 = np.concatenate([q0, np.zeros((q0.shape[0], 4))], axis=1)
    z, _ = rk4(rhs, z0, 1.0 / substeps, substeps)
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
