"""The kinematic simulator against independent integrations and exact answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from convnav.controller import field_jacobian, power_field
from convnav.errors import InvalidParameterError
from convnav.grid_hill import GridHill
from convnav.plan import Plan, Segments
from convnav.simulate import circle_particles, simulate
from tests.problems import PAPER, QuadraticHill, random_plan


def _reference(plan: Plan, hill, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each point integrated on its own with DOP853 at rtol 1e-12, plus Phi of the first."""
    ends = []
    for i, q0 in enumerate(points):
        y = np.concatenate([q0, np.eye(2).ravel()]) if i == 0 else q0.copy()
        for th, p, al, dur in zip(*(getattr(plan.segments, n) for n in
                                    ("theta", "p", "alpha", "duration")), strict=True):
            def rhs(_t, z, th=th, p=p, al=al):
                f = power_field(hill, z[:2], th, p, al)
                if z.size == 2:
                    return f
                jac = field_jacobian(hill, z[:2], th, p, al)
                return np.concatenate([f, (jac @ z[2:].reshape(2, 2)).ravel()])

            y = solve_ivp(rhs, (0.0, dur), y, method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
        ends.append(y)
    return np.array([e[:2] for e in ends]), ends[0][2:].reshape(2, 2)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_independent_high_accuracy_integration(seed: int) -> None:
    rng = np.random.default_rng(seed)
    plan = random_plan(rng, k=5)
    res = simulate(plan, PAPER, particles=12, keep_trajectories=True)
    pts = np.vstack([np.asarray(plan.start)[None], res.particle_starts])
    ends, phi = _reference(plan, PAPER, pts)
    assert np.max(np.abs(res.end - ends[0])) < 1e-6
    assert np.max(np.abs(res.particle_ends - ends[1:])) < 1e-6
    assert np.max(np.abs(res.linearized.phi - phi)) < 1e-6
    # log det Phi integrated as int tr J dt (Liouville) against the reference's determinant
    assert abs(res.linearized.log_E_a - math.log(np.linalg.det(phi))) < 1e-6
    assert res.trajectories is not None
    np.testing.assert_array_equal(res.trajectories.nominal[-1], res.end)


def _polygon_factor(n: int) -> float:
    """Area of the regular n-gon inscribed in the unit circle over the circle's area."""
    return n * math.sin(2 * math.pi / n) / (2 * math.pi)


def test_linear_field_gives_the_exact_particle_ellipse() -> None:
    """On h = q^T A q / 2 + b^T q with p = 0 the field alpha R(theta)(A q + b) is linear,
    so the particles end at nominal + Phi (circle) with Phi the product of exponentials."""
    a = np.array([[0.8, 0.3], [0.3, -0.5]])
    hill = QuadraticHill(a, [1.0, 2.0])
    seg = Segments(theta=[0.4, 2.0, -1.0], p=[0.0, 0.0, 0.0], alpha=[0.5, 0.3, 0.7],
                   duration=[1.0, 0.7, 1.3])
    plan = Plan(hill={"kind": "quadratic"}, start=(0.2, -0.1), goal=(0.0, 0.0), segments=seg,
                uncertainty_radius=0.2)
    n = 16
    res = simulate(plan, hill, particles=n)
    phi = np.eye(2)
    for th, al, dur in zip(seg.theta, seg.alpha, seg.duration, strict=True):
        c, s = math.cos(th), math.sin(th)
        phi = expm(al * np.array([[c, -s], [s, c]]) @ a * dur) @ phi
    unit = circle_particles(np.zeros(2), 1.0, n)
    np.testing.assert_allclose(res.particle_ends - res.end, 0.2 * unit @ phi.T, atol=1e-8)
    np.testing.assert_allclose(res.linearized.phi, phi, atol=1e-8)
    assert abs(res.E_a - np.linalg.det(phi) * _polygon_factor(n)) < 1e-7
    assert abs(res.E_m - np.max(np.linalg.norm(unit @ phi.T, axis=1))) < 1e-7


def test_log_det_phi_holds_where_the_entries_determinant_cancels() -> None:
    """Gradient descent (theta = pi, p = 0) on a quadratic hill with Hessian eigenvalues
    0.01 and 5 along the diagonals: Phi = expm(-t A), whose entries stay near e^-0.1 / 2
    while det Phi = e^-(0.01 + 5) t = e^-50.1 at t = 10. The entries' determinant cancels
    to round-off there (the integrator's 1e-8 on entries of 0.45); log det Phi, integrated
    as int tr J dt, is exact."""
    v = np.array([[1.0, -1.0], [1.0, 1.0]]) / math.sqrt(2.0)
    a = v @ np.diag([0.01, 5.0]) @ v.T
    start = np.array([-5.0, -5.0])
    hill = QuadraticHill(a, -a @ (start + 50.0 * v[:, 0]))  # the minimum 50 away, slow side
    seg = Segments(theta=[math.pi], p=[0.0], alpha=[1.0], duration=[10.0])
    plan = Plan(hill={"kind": "quadratic"}, start=tuple(start), goal=(0.0, 0.0),
                segments=seg, uncertainty_radius=0.2)
    lin = simulate(plan, hill, particles=8).linearized
    assert abs(lin.log_E_a - (-50.1)) < 1e-9
    assert abs(math.log(lin.E_a) - (-50.1)) < 1e-9
    np.testing.assert_allclose(lin.phi, expm(-10.0 * a), atol=1e-7)


def test_linearized_prediction_agrees_as_radius_shrinks() -> None:
    plan = random_plan(np.random.default_rng(3), k=8)
    errors = []
    for r in (1e-2, 1e-3, 1e-4):
        res = simulate(plan, PAPER, radius=r)
        errors.append(abs(res.E_a / (res.linearized.E_a * _polygon_factor(40)) - 1))
        # E_m over 40 discrete particles is at most sigma_max and at least cos(pi/40) of it.
        assert res.E_m <= res.linearized.E_m * (1 + 20 * r)
        assert res.E_m >= res.linearized.E_m * (math.cos(math.pi / 40) - 20 * r)
    assert errors[2] < 1e-3
    assert errors[2] < errors[0] / 10  # first order: the gap shrinks with r


def test_still_plan_keeps_the_circle() -> None:
    seg = Segments(theta=[0.0], p=[1.0], alpha=[0.0], duration=[1.0])
    plan = Plan(hill={"kind": "paper"}, start=(0.0, 1.0), goal=(0.0, 1.0), segments=seg)
    res = simulate(plan)
    assert abs(res.E_a - _polygon_factor(40)) < 1e-12
    assert abs(res.E_m - 1.0) < 1e-12 and res.goal_reached and res.path_length == 0.0


def test_path_length_of_a_constant_speed_plan() -> None:
    seg = Segments(theta=[0.3, -0.2], p=[1.0, 1.0], alpha=[0.05, 0.02], duration=[2.0, 3.0])
    plan = Plan(hill={"kind": "paper"}, start=(0.0, 1.0), goal=(0.0, 1.0), segments=seg)
    assert abs(simulate(plan).path_length - (0.05 * 2 + 0.02 * 3)) < 1e-9


def test_observer_sees_every_segment() -> None:
    plan = random_plan(np.random.default_rng(4), k=4)
    seen: list[int] = []

    def observer(k, t, nominal, particles, phi) -> None:
        seen.append(k)
        assert particles.shape[1:] == (40, 2) and nominal.shape[1] == 2 and phi.shape[1:] == (2, 2)

    res = simulate(plan, observer=observer)
    assert seen == [0, 1, 2, 3]
    assert res.boundaries.shape == (5, 2)


def test_runs_on_a_grid_hill() -> None:
    xs, ys = np.meshgrid(np.linspace(-2, 2, 81), np.linspace(0, 2.5, 51))
    grid = GridHill(PAPER.height(np.stack([xs, ys], -1)), (-2, 2), (0, 2.5))
    plan = random_plan(np.random.default_rng(5), k=5)
    a, b = simulate(plan, grid), simulate(plan, PAPER)
    assert abs(a.log_E_a - b.log_E_a) < 1e-3 and np.max(np.abs(a.end - b.end)) < 1e-4


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [({"particles": 2}, "particles"), ({"rtol": 0.0}, "rtol"), ({"radius": -1.0}, "radius"),
     ({"atol": float("nan")}, "atol")],
)
def test_bad_parameters(kwargs, needle) -> None:
    plan = random_plan(np.random.default_rng(6), k=1)
    with pytest.raises(InvalidParameterError, match=needle):
        simulate(plan, **kwargs)


def test_carried_first_steps_save_evaluations_not_accuracy() -> None:
    """Each integration starts with the last whole step of the one before (``carry_step``):
    fewer evaluations than scipy's fresh first step per segment, the same ends to within
    the integrator's tolerance."""
    plan = random_plan(np.random.default_rng(3), k=12)
    carried, fresh = (simulate(plan, PAPER, particles=8, carry_step=c) for c in (True, False))
    assert carried.n_evaluations < 0.8 * fresh.n_evaluations
    assert np.max(np.abs(carried.particle_ends - fresh.particle_ends)) < 1e-7
    assert abs(carried.linearized.log_E_a - fresh.linearized.log_E_a) < 1e-7
