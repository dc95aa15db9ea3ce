"""The power controller (6): field, exact Jacobian, velocity <-> (theta, alpha)."""

from __future__ import annotations

import numpy as np

from convnav.controller import (
    action_from_velocity,
    field_jacobian,
    power_field,
    speed,
    velocity_from_action,
)
from tests.problems import PAPER


def _samples(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    return (
        PAPER.domain.sample(rng, n),
        rng.uniform(-np.pi, np.pi, n),
        rng.uniform(-1.0, 3.0, n),
        rng.uniform(0.0, 2.0, n),
    )


def test_field_matches_definition() -> None:
    q, th, p, al = _samples(200)
    g = PAPER.gradient(q)
    c, s = np.cos(th), np.sin(th)
    rg = np.stack([c * g[:, 0] - s * g[:, 1], s * g[:, 0] + c * g[:, 1]], -1)
    expect = al[:, None] * rg / np.linalg.norm(g, axis=-1)[:, None] ** p[:, None]
    np.testing.assert_allclose(power_field(PAPER, q, th, p, al), expect, rtol=1e-13)


def test_constant_speed_controller_has_speed_alpha() -> None:
    q, th, _, al = _samples(100)
    f = power_field(PAPER, q, th, 1.0, al)
    np.testing.assert_allclose(np.linalg.norm(f, axis=-1), al, rtol=1e-13)
    np.testing.assert_allclose(speed(PAPER, q, 1.0, al), al, rtol=1e-13)


def test_field_jacobian_matches_central_differences() -> None:
    q, th, p, al = _samples(300, seed=1)
    jac = field_jacobian(PAPER, q, th, p, al)
    h = 1e-6  # f is analytic; truncation ~ h^2 |f'''| and round-off ~ 1e-16 |f| / h: ~1e-9
    for k in range(2):
        e = np.zeros(2)
        e[k] = h
        fd = (power_field(PAPER, q + e, th, p, al) - power_field(PAPER, q - e, th, p, al)) / (2 * h)
        np.testing.assert_allclose(jac[:, :, k], fd, atol=1e-7 * (1 + np.abs(fd).max()))


def test_velocity_action_round_trip() -> None:
    q, _, p, _ = _samples(300, seed=2)
    rng = np.random.default_rng(3)
    v = rng.normal(size=(300, 2))
    th, al = action_from_velocity(PAPER, q, v, p)
    assert np.all(np.abs(th) <= np.pi) and np.all(al >= 0)
    np.testing.assert_allclose(velocity_from_action(PAPER, q, th, p, al), v, atol=1e-12)


def test_zero_velocity_gives_zero_alpha() -> None:
    th, al = action_from_velocity(PAPER, [0.2, 1.0], [0.0, 0.0], 1.5)
    assert al == 0.0 and th == 0.0
