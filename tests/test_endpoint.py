"""T-OPT's end-point objective: Phi inside the NLP, the closed-form sigma_max, the presets
m2e/m8e and their flags."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from convnav.cli import main
from convnav.experiment.config import parse_methods
from convnav.methods import EXTRA_METHODS, METHODS
from convnav.simulate import simulate
from convnav.topt import Topt
from convnav.topt.nlp import SIGMA_SMOOTHING, log_sigma_max
from convnav.topt.presets import ENDPOINT_GUESS_ITERATIONS, topt_preset
from convnav.topt.problem import Guess, Mode, Objective
from tests.problems import PAPER

PAIR = ((-1.5, 0.3), (1.2, 2.0))  # the principal direction rotates along m2's plan

_M = ca.SX.sym("m", 2, 2)
LOG_SMAX = ca.Function("log_smax", [_M], [log_sigma_max(_M), ca.gradient(log_sigma_max(_M), _M)])


def test_closed_form_sigma_max_matches_svd_and_stays_smooth() -> None:
    rng = np.random.default_rng(5)
    for _ in range(200):
        a = rng.normal(size=(2, 2))
        value = float(LOG_SMAX(a)[0])
        assert value == pytest.approx(np.log(np.linalg.svd(a, compute_uv=False)[0]),
                                      abs=1e-7)
    # Nearly equal and equal singular values: within the stated smoothing, finite gradient.
    for gap in (1e-3, 1e-6, 0.0):
        u, _ = np.linalg.qr(rng.normal(size=(2, 2)))
        v, _ = np.linalg.qr(rng.normal(size=(2, 2)))
        a = u @ np.diag([1.0 + gap, 1.0]) @ v.T
        value, grad = LOG_SMAX(a)
        exact = np.log(1.0 + gap)
        assert 0.0 <= float(value) - exact <= SIGMA_SMOOTHING  # an upper bound, that close
        assert np.all(np.isfinite(np.asarray(grad)))


def test_phi_of_the_nlp_is_the_simulators_linearized_prediction(topt: Topt) -> None:
    opts = topt_preset("m2e")
    res = topt.solve(*PAIR, opts)
    assert res.feasible, res.solver_status
    nlp, _ = topt.nlp(opts)
    w = nlp.pack(PAPER, Guess(res.positions, res.velocities, res.powers, "result"), opts)
    sim = simulate(res.plan, PAPER, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(nlp.end_transition(w), sim.linearized.phi, atol=1e-6)
    # and the cost's two logs are those of the same Phi
    assert res.terms["J_Dm"] == pytest.approx(
        opts.weights.endpoint_max * np.log(sim.linearized.E_m), rel=1e-4)
    assert res.terms["J_Da"] == pytest.approx(
        opts.weights.endpoint_det * np.log(sim.linearized.E_a), rel=1e-4)


def test_endpoint_objective_lowers_the_end_spread_where_the_direction_rotates(
        topt: Topt) -> None:
    paper = topt.solve(*PAIR, topt_preset("m2"))
    ends = topt.solve(*PAIR, topt_preset("m2e"))
    assert paper.feasible and ends.feasible
    a, b = simulate(paper.plan, PAPER), simulate(ends.plan, PAPER)
    assert b.log_E_m < a.log_E_m - 0.2 and b.goal_reached
    # the principal direction does rotate along the paper's plan
    traj = simulate(paper.plan, PAPER, keep_trajectories=True).trajectories
    assert traj is not None
    first = np.linalg.svd(traj.phi[len(traj.phi) // 4])[0][:, 0]
    last = np.linalg.svd(traj.phi[-1])[0][:, 0]
    assert abs(float(first @ last)) < 0.9


def test_guess_solve_is_cut_off_only_without_divergence_constraints(
        topt: Topt, monkeypatch) -> None:
    seen: list[tuple[Objective, int, Mode]] = []
    solve = Topt._solve  # every solve, the inner ones included, runs through it

    def spy(self: Topt, *args, **kwargs):  # type: ignore[no-untyped-def]
        o = args[2]
        seen.append((o.objective, o.max_iter, o.mode))
        return solve(self, *args, **kwargs)

    monkeypatch.setattr(Topt, "_solve", spy)
    for name in ("m2e", "m8e"):
        seen.clear()
        res = topt.solve(*PAIR, topt_preset(name))
        assert res.feasible
        guess = seen[1]  # seen[0] is the call above
        assert guess[0] is Objective.CONVERGENT
        want = ENDPOINT_GUESS_ITERATIONS if guess[2] is Mode.NONE else topt_preset(name).max_iter
        assert guess[1] == want
        assert seen[2][0] is Objective.ENDPOINT


def test_presets_and_flags(tmp_path: Path, capsys) -> None:
    assert {"m2e", "m8e"} <= set(EXTRA_METHODS) and "m2e" not in METHODS
    assert topt_preset("m2e").objective is Objective.ENDPOINT
    assert topt_preset("m8e").mode.value == "da"
    assert parse_methods("all,m2e,m8e")[-2:] == ("m2e", "m8e")
    base = ["--start", "-1.5", "0.3", "--goal", "-1.2", "0.6", "--out", str(tmp_path / "x")]
    assert main(["plan", "--method", "topt", "--objective", "endpoint", "--n", "12",
                 *base]) == 0
    assert "status converged" in capsys.readouterr().out
    for method in ("m1", "b-rrt"):
        assert main(["plan", "--method", method, "--objective", "endpoint", *base]) == 2
        assert "--objective" in capsys.readouterr().err
