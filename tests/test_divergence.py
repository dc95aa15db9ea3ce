"""Divergence metrics: closed forms against eigvalsh, exact gradients against central
differences, and the paper's Lemmas 1 and 2 as property tests."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from convnav.controller import action_from_velocity, field_jacobian
from convnav.divergence import (
    HeadingInterval,
    contracting_headings,
    divergence_heading,
    divergence_velocity,
    metrics_from_jacobian,
    strict_contraction_possible,
)
from tests.problems import PAPER


def _eig(jac: np.ndarray) -> np.ndarray:
    return np.linalg.eigvalsh(0.5 * (jac + np.swapaxes(jac, -1, -2)))


def test_metrics_equal_eigvalsh_heading_form() -> None:
    rng = np.random.default_rng(0)
    n = 2000
    q = PAPER.domain.sample(rng, n)
    th = rng.uniform(-np.pi, np.pi, n)
    p = rng.uniform(-1.0, 3.0, n)
    al = rng.uniform(0.01, 2.0, n)
    ev = _eig(field_jacobian(PAPER, q, th, p, al))
    d = divergence_heading(PAPER, q, th, p, al)
    scale = np.max(np.abs(ev), axis=-1)
    # 1e-10 relative to the largest eigenvalue magnitude: the closed form and LAPACK differ
    # only by round-off (measured max ~1e-15).
    assert np.max(np.abs(d.average - ev.mean(-1)) / scale) < 1e-10
    assert np.max(np.abs(d.maximum - ev[:, 1]) / scale) < 1e-10


def test_metrics_equal_eigvalsh_velocity_form() -> None:
    rng = np.random.default_rng(1)
    n = 2000
    q = PAPER.domain.sample(rng, n)
    v = rng.normal(scale=0.05, size=(n, 2))
    p = rng.uniform(0.0, 2.0, n)
    th, al = action_from_velocity(PAPER, q, v, p)
    ev = _eig(field_jacobian(PAPER, q, th, p, al))
    d = divergence_velocity(PAPER, q, v, p)
    scale = np.max(np.abs(ev), axis=-1)
    assert np.max(np.abs(d.average - ev.mean(-1)) / scale) < 1e-10
    assert np.max(np.abs(d.maximum - ev[:, 1]) / scale) < 1e-10


def test_metrics_from_jacobian_on_a_known_matrix() -> None:
    # sym part [[1, 2], [2, -2]] has eigenvalues 2 and -3.
    avg, mx = metrics_from_jacobian(np.array([[1.0, 3.0], [1.0, -2.0]]))
    assert avg == -0.5 and abs(mx - 2.0) < 1e-15


def _central_grad(fun, z: np.ndarray, h: float) -> np.ndarray:
    out = np.empty(z.shape)
    for k in range(z.shape[1]):
        e = np.zeros(z.shape[1])
        e[k] = h
        out[:, k] = (fun(z + e) - fun(z - e)) / (2 * h)
    return out


def _away_from_double_eigenvalue(jac: np.ndarray) -> np.ndarray:
    ev = _eig(jac)
    return (ev[:, 1] - ev[:, 0]) > 1e-3 * (1 + np.abs(ev).max(-1))


# Gradient tolerance. Central differences with h = 1e-6 have truncation error
# ~h^2 |d^3 D| (~1e-12 x up to 1e3 here) and round-off ~eps |D| / h (~1e-10 x |D|); the
# measured worst disagreement is ~3e-9 of the gradient's scale, so 1e-6 relative (plus a
# matching absolute floor) flags any wrong term while tolerating round-off.
RTOL_GRAD = 1e-6


def test_velocity_gradients_match_central_differences() -> None:
    rng = np.random.default_rng(2)
    n = 400
    q = PAPER.domain.sample(rng, n)
    v = rng.normal(scale=0.05, size=(n, 2))
    p = rng.uniform(0.0, 2.0, n)
    d = divergence_velocity(PAPER, q, v, p, with_gradient=True)
    th, al = action_from_velocity(PAPER, q, v, p)
    ok = _away_from_double_eigenvalue(field_jacobian(PAPER, q, th, p, al))
    z = np.concatenate([q, v, p[:, None]], axis=1)

    def da(zz):
        return divergence_velocity(PAPER, zz[:, :2], zz[:, 2:4], zz[:, 4]).average

    def dm(zz):
        return divergence_velocity(PAPER, zz[:, :2], zz[:, 2:4], zz[:, 4]).maximum

    for exact, fun in ((d.grad_average, da), (d.grad_maximum, dm)):
        fd = _central_grad(fun, z, 1e-6)
        assert exact is not None
        scale = 1 + np.abs(fd).max(axis=1, keepdims=True)
        assert np.max((np.abs(exact - fd) / scale)[ok]) < RTOL_GRAD
    assert d.variables == ("x", "y", "vx", "vy", "p")


def test_heading_gradients_match_central_differences() -> None:
    rng = np.random.default_rng(3)
    n = 400
    q = PAPER.domain.sample(rng, n)
    th = rng.uniform(-np.pi, np.pi, n)
    p = rng.uniform(0.0, 2.0, n)
    al = rng.uniform(0.01, 1.0, n)
    d = divergence_heading(PAPER, q, th, p, al, with_gradient=True)
    ok = _away_from_double_eigenvalue(field_jacobian(PAPER, q, th, p, al))
    z = np.concatenate([q, th[:, None], p[:, None]], axis=1)

    def da(zz):
        return divergence_heading(PAPER, zz[:, :2], zz[:, 2], zz[:, 3], al).average

    def dm(zz):
        return divergence_heading(PAPER, zz[:, :2], zz[:, 2], zz[:, 3], al).maximum

    for exact, fun in ((d.grad_average, da), (d.grad_maximum, dm)):
        fd = _central_grad(fun, z, 1e-6)
        assert exact is not None
        scale = 1 + np.abs(fd).max(axis=1, keepdims=True)
        assert np.max((np.abs(exact - fd) / scale)[ok]) < RTOL_GRAD
    assert d.variables == ("x", "y", "theta", "p")


def test_velocity_and_heading_forms_agree() -> None:
    rng = np.random.default_rng(4)
    q = PAPER.domain.sample(rng, 300)
    v = rng.normal(scale=0.05, size=(300, 2))
    p = rng.uniform(0.0, 2.0, 300)
    th, al = action_from_velocity(PAPER, q, v, p)
    a = divergence_velocity(PAPER, q, v, p)
    b = divergence_heading(PAPER, q, th, p, al)
    np.testing.assert_allclose(a.average, b.average, atol=1e-13)
    np.testing.assert_allclose(a.maximum, b.maximum, atol=1e-13)


finite = {"allow_nan": False, "allow_infinity": False}


@settings(max_examples=300, deadline=None)
@given(
    x=st.floats(-2.0, 2.0, **finite),
    y=st.floats(0.0, 2.5, **finite),
    theta=st.floats(-np.pi, np.pi, **finite),
    alpha=st.floats(1e-3, 10.0, **finite),
)
def test_lemma1_constant_speed_never_strictly_contracts(x, y, theta, alpha) -> None:
    """Lemma 1: with p = 1, D_m >= 0 at every point and heading."""
    q = np.array([x, y])
    dm = float(divergence_heading(PAPER, q, theta, 1.0, alpha).maximum)
    scale = np.abs(np.linalg.eigvals(field_jacobian(PAPER, q, theta, 1.0, alpha))).max()
    assert dm >= -1e-12 * (1 + scale)


def test_lemma2_condition_decides_existence_and_interval_matches_sweep() -> None:
    """Lemma 2 / eq. (15): a heading with D_m < 0 exists iff det(H)(p - 1) < 0, and the
    interval of eq. (13) is exactly the set a dense sweep finds."""
    rng = np.random.default_rng(5)
    n = 600
    q = PAPER.domain.sample(rng, n)
    p = rng.uniform(0.0, 2.0, n)
    thetas = np.linspace(-np.pi, np.pi, 7201)
    dm = divergence_heading(PAPER, q[:, None, :], thetas[None, :], p[:, None], 1.0).maximum
    possible = strict_contraction_possible(PAPER, q, p)
    assert 0.2 < possible.mean() < 0.8  # both cases are well represented
    assert np.all(dm[possible].min(axis=1) < 0.0)
    scale = np.abs(dm).max(axis=1)
    assert np.all(dm[~possible].min(axis=1) >= -1e-12 * scale[~possible])
    interval = contracting_headings(PAPER, q, p)
    np.testing.assert_array_equal(interval.exists, possible)
    column = HeadingInterval(
        interval.center[:, None], interval.half_width[:, None], interval.exists[:, None]
    )
    inside = column.contains(thetas[None, :])
    negative = dm < 0.0
    # They may differ only within one sweep step of an interval end.
    step = thetas[1] - thetas[0]
    mismatch = inside != negative
    if mismatch.any():
        rows, cols = np.nonzero(mismatch)
        lo = interval.center[rows] - interval.half_width[rows]
        hi = interval.center[rows] + interval.half_width[rows]
        t = thetas[cols]
        dist = np.minimum(
            np.abs(np.angle(np.exp(1j * (t - lo)))), np.abs(np.angle(np.exp(1j * (t - hi))))
        )
        assert np.all(dist < step)
    # The interval's centre is the most contracting heading.
    best = thetas[np.argmin(dm, axis=1)]
    gap = np.abs(np.angle(np.exp(1j * (best - interval.center))))
    assert np.all(gap[possible] < 2 * step)


def test_eq17_curvature_sign_and_power() -> None:
    """(17): positive curvature needs p < 1, negative curvature needs p > 1."""
    rng = np.random.default_rng(6)
    q = PAPER.domain.sample(rng, 500)
    u = q[:, 0] * (1 + q[:, 1])
    sign = np.sign(np.cos(u) * (2 * u * np.sin(u) - np.cos(u)))  # det Hess h by hand
    for p, expect_sign in ((0.5, 1), (1.5, -1)):
        np.testing.assert_array_equal(strict_contraction_possible(PAPER, q, p), sign == expect_sign)
    assert not strict_contraction_possible(PAPER, q, 1.0).any()
