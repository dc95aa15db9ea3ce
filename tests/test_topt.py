"""T-OPT: optimality, constraints, executability, infeasibility, backends, post-processing,
bad input."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from convnav.discretization import Discretization
from convnav.divergence import divergence_velocity
from convnav.errors import InvalidParameterError
from convnav.grid_hill import GridHill
from convnav.planning import PlanningProblem
from convnav.topt import Guess, Mode, Status, Topt, ToptOptions, Transcription
from convnav.topt.assess import assess
from convnav.topt.presets import topt_preset
from convnav.topt.problem import straight_line_guess
from tests.problems import PAPER

PAIR = ((-0.6, 0.4), (0.5, 1.6))
EASY = ((0.2, 1.0), (0.6, 1.3))


def _restore(nlp, prm, w, active_rows, fixed, targets, iters=20):
    """Newton projection back onto g[active] = targets with the variables in ``fixed`` held."""
    for _ in range(iters):
        g, jac = nlp.f_jac_g(w, prm)
        r = np.asarray(g).ravel()[active_rows] - targets
        if np.max(np.abs(r), initial=0.0) < 1e-13:
            break
        j = np.asarray(jac.full())[active_rows]
        j[:, fixed] = 0.0
        w = w - np.linalg.lstsq(j, r, rcond=None)[0]
    return w


@pytest.mark.parametrize("preset", ["m2", "m8"])
def test_converged_solution_is_feasible_and_locally_optimal(topt: Topt, preset: str) -> None:
    opts = topt_preset(preset)
    res = topt.solve(*PAIR, opts)
    assert res.status is Status.CONVERGED and res.feasible
    assert abs(sum(res.terms.values()) - res.objective) < 1e-12
    a = assess(res, PAPER, opts.mode)
    assert a.success and a.drift < 1e-4
    nlp, _ = topt.nlp(opts)
    prm = nlp.parameters(opts)
    lbx, ubx = nlp.bounds(PlanningProblem(PAPER, *PAIR), opts)
    w = nlp.pack(PAPER, Guess(res.positions, res.velocities, res.powers, "result"), opts)
    # The slacks are not part of the result; recover them at the optimum (s = max(D_m, -eps)).
    g = np.asarray(nlp.f_g(w, prm)).ravel()
    tol = 1e-7
    active = (nlp.lbg == nlp.ubg) | (np.abs(g - nlp.lbg) < tol) | (np.abs(g - nlp.ubg) < tol)
    # Variables near a bound (IPOPT stops ~1e-4 inside an active bound) are held fixed.
    fixed = np.flatnonzero((np.abs(w - lbx) < 1e-3) | (np.abs(w - ubx) < 1e-3))
    f0 = float(nlp.f_obj(w, prm)[0])
    jac = np.asarray(nlp.f_jac_g(w, prm)[1].full())[active]
    jac[:, fixed] = 0.0
    free = np.setdiff1d(np.arange(w.size), fixed)
    _, sv, vt = np.linalg.svd(jac[:, free])
    null = vt[np.sum(sv > 1e-9 * sv[0]):].T
    assert null.shape[1] > 10
    rng = np.random.default_rng(0)
    for _ in range(20):
        step = np.zeros_like(w)
        step[free] = null @ rng.normal(size=null.shape[1])
        step *= 1e-4 / np.linalg.norm(step)
        w2 = _restore(nlp, prm, w + step, active, fixed, g[active])
        g2 = np.asarray(nlp.f_g(w2, prm)).ravel()
        assert np.all(g2 >= nlp.lbg - 1e-9) and np.all(g2 <= nlp.ubg + 1e-9)
        # IPOPT relaxes bounds by 1e-8 (bound_relax_factor), so the optimum may sit that
        # far outside; the perturbation itself never moves a bounded variable.
        assert np.all(w2 >= lbx - 1e-7) and np.all(w2 <= ubx + 1e-7)
        assert float(nlp.f_obj(w2, prm)[0]) >= f0 - 1e-10


def test_da_constraint_holds_at_every_waypoint(topt: Topt) -> None:
    res = topt.solve(*PAIR, topt_preset("m9"))
    assert res.feasible
    d = divergence_velocity(PAPER, res.positions[:-1], res.velocities[:-1], res.powers[:-1])
    assert np.all(d.average < 0.0)
    np.testing.assert_array_equal(res.powers, 1.0)
    assert assess(res, PAPER, Mode.DA).goal_reached


def test_dm_constraint_holds_when_found(topt: Topt) -> None:
    # Trial 87 of the experiment: start and goal square in one curvature cell.
    res = topt.solve((1.520392485216279, 0.5569785888211304),
                     (1.249341592445016, 0.7045702658368145), topt_preset("m5"))
    assert res.feasible, res.solver_status
    a = assess(res, PAPER, Mode.DM)
    d = divergence_velocity(PAPER, res.positions[:-1], res.velocities[:-1], res.powers[:-1])
    assert np.all(d.maximum < 0.0) and a.success
    assert a.simulation.path_contracting and res.stats["path_max_D_m"] < 0.0
    # D_m < 0 along the whole path bounds the linearized spread: sigma_max(Phi) < 1.
    assert a.simulation.linearized.E_m < 1.0


def test_dm_with_p_fixed_at_one_is_reported_infeasible_without_solving(topt: Topt) -> None:
    res = topt.solve(*PAIR, replace(topt_preset("m5"), p_fixed=1.0))
    assert res.status is Status.INFEASIBLE and not res.feasible
    assert res.iterations == 0 and "Lemma 1" in res.solver_status
    assert res.plan.meta["solve"]["feasible"] is False


def test_exact_transcription_is_executed_and_euler_drifts(topt: Topt) -> None:
    exact = topt.solve(*PAIR, topt_preset("m2"))
    euler = topt.solve(*PAIR, replace(topt_preset("m2"), transcription=Transcription.EULER))
    a, b = assess(exact, PAPER, Mode.NONE), assess(euler, PAPER, Mode.NONE)
    assert a.drift < 1e-4 and a.goal_reached
    assert b.drift > 100 * a.drift


def test_casadi_divergence_matches_numpy(topt: Topt) -> None:
    opts = topt_preset("m2")
    nlp, _ = topt.nlp(opts)
    rng = np.random.default_rng(1)
    g = straight_line_guess(PlanningProblem(PAPER, *PAIR), opts)
    guess = Guess(g.positions + rng.normal(scale=0.05, size=g.positions.shape),
                  g.velocities * rng.uniform(0.5, 2.0, size=g.velocities.shape),
                  rng.uniform(0, 2, g.powers.shape), "random")
    da = np.asarray(nlp.f_da(nlp.pack(PAPER, guess, opts))).ravel()
    ref = divergence_velocity(PAPER, guess.positions[:-1], guess.velocities[:-1],
                              guess.powers[:-1]).average
    np.testing.assert_allclose(da, ref, rtol=1e-10, atol=1e-14)


def test_three_backends_reach_the_same_objective(topt: Topt) -> None:
    """Same problem, three solvers. On this pair all three converge, and their objectives
    agree to 1e-6 relative: IPOPT stops at tol 1e-8, SLSQP at an objective change of 1e-12
    (after scaling by 100), SCP at a step of 1e-9, so the agreement is limited by the
    solvers' stopping rules, not by the problem (measured on this grid of 30 segments: 9
    significant digits; on 50 segments 7, at four times the solve time)."""
    # The wall-clock limit is lifted (600 s instead of 60): this test is about where the
    # solvers end, not how fast; SCP hit 60 s once when the machine was shared.
    opts = replace(topt_preset("m2"), max_iter=400, grid=Discretization(30, 40.0),
                   time_limit=600.0)
    pair = ((0.548, 0.102), (-0.921, 0.041))
    results = {b: topt.solve(*pair, opts, backend=b) for b in ("ipopt", "scp", "slsqp")}
    for name, r in results.items():
        assert r.converged, (name, r.status, r.solver_status)
        assert r.max_violation < 1e-6
    ref = results["ipopt"].objective
    for name in ("scp", "slsqp"):
        assert abs(results[name].objective - ref) <= 1e-6 * abs(ref), name
    for r in results.values():
        assert r.plan.meta["solve"]["backend"] == r.backend


def test_post_processing_never_worsens_the_objective(topt: Topt) -> None:
    first = topt.solve(*PAIR, topt_preset("m9"))
    assert first.feasible
    # Post-process the p = 1 plan with the power controller free and D_a < 0 kept.
    res = topt.solve(*PAIR, topt_preset("m8"), init=first.plan)
    assert res.plan.meta["init"] == "plan_exact"
    assert res.initial_violation < 1e-6  # the embedding of a grid plan is exact
    assert res.feasible and res.objective <= res.initial_objective + 1e-12
    # A plan on another grid is resampled and still optimizes.
    other = topt.solve(*PAIR, replace(topt_preset("m2"), grid=Discretization(30, 60.0)))
    res2 = topt.solve(*PAIR, topt_preset("m2"), init=other.plan)
    assert res2.plan.meta["init"] == "plan_resampled" and res2.feasible


def test_topt_on_a_grid_hill(topt: Topt) -> None:
    xs, ys = np.meshgrid(np.linspace(-2, 2, 41), np.linspace(0, 2.5, 26))
    grid = GridHill(PAPER.height(np.stack([xs, ys], -1)), (-2, 2), (0, 2.5))
    opts = replace(topt_preset("m2"), grid=Discretization(20, 100.0))
    on_grid = Topt(grid).solve(*EASY, opts)
    on_paper = topt.solve(*EASY, opts)
    assert on_grid.feasible
    assert abs(on_grid.objective - on_paper.objective) < 1e-2 * abs(on_paper.objective)
    assert on_grid.plan.hill["kind"] == "grid"


@pytest.mark.parametrize(
    ("call", "needle"),
    [
        (lambda t: t.solve((3.0, 1.0), (0, 1)), "`start`"),
        (lambda t: t.solve((0.0, 1.0), (0, 2.6)), "`goal`"),
        (lambda t: t.solve((0.0, 1.0), (0, 2), ToptOptions(p_min=2.0, p_max=0.0)), "p_min"),
        (lambda t: t.solve((0.0, 1.0), (0, 2), ToptOptions(grid=Discretization(1))), "`n`"),
        (lambda t: t.solve((0.0, 1.0), (0, 2), ToptOptions(grid=Discretization(10, 0.0))),
         "`dt`"),
        (lambda t: t.solve((0.0, 1.0), (0, 2), ToptOptions(mode="dx")), "`mode`"),
        (lambda t: ToptOptions(step_error=-1e-3), "`step_error`"),
        (lambda t: ToptOptions(step_error=np.nan), "`step_error`"),
        (lambda t: ToptOptions(stop_when_feasible=1), "`stop_when_feasible`"),  # type: ignore[arg-type]
        (lambda t: t.solve((0.0, 1.0), (0, 2), backend="cplex"), "`backend`"),
        (lambda t: t.solve((np.nan, 1.0), (0, 2)), "`start`"),
    ],
)
def test_bad_input_is_refused(topt: Topt, call, needle: str) -> None:
    with pytest.raises(InvalidParameterError, match=needle):
        call(topt)


def test_cost_terms_recomputed_independently_from_the_waypoints(topt: Topt) -> None:
    """Cost (18)-(19) from a result's waypoints with numpy and the paper's weights:
    J_Da = sigma mean D_a, J_Dm = nu mean max(D_m, -epsilon), J_accel = gamma mean
    |v_{i+1} - v_i|^2, J_path = rho mean |v_i|^2, each over the N - 1 segments."""
    opts = topt_preset("m2")
    res = topt.solve(*PAIR, opts)
    assert res.feasible
    pos, vel, pw = res.positions, res.velocities, res.powers
    k = pos.shape[0] - 1
    d = divergence_velocity(PAPER, pos[:-1], vel[:-1], pw[:-1])
    sigma, nu, gamma, rho, eps = 30.0, 2.0, 1e5, 1e4, 1.0  # the paper's (sec. 2.4)
    expect = {
        "J_Da": sigma * float(np.sum(d.average)) / k,
        "J_Dm": nu * float(np.sum(np.maximum(d.maximum, -eps))) / k,
        "J_accel": gamma * float(np.sum((vel[1:] - vel[:-1]) ** 2)) / k,
        "J_path": rho * float(np.sum(vel[:-1] ** 2)) / k,
    }
    scale = sum(abs(v) for v in expect.values())
    for name, value in expect.items():
        # The epigraph slack meets max(D_m, -eps) at the optimum to the solver's tolerance.
        assert abs(res.terms[name] - value) < 1e-6 * scale, (name, res.terms[name], value)
    assert abs(res.objective - sum(expect.values())) < 1e-6 * scale
    # Both divergence terms are active and differ, so swapping sigma and nu shows.
    swapped = nu * float(np.sum(d.average)) / k + sigma * float(
        np.sum(np.maximum(d.maximum, -eps))) / k
    assert abs(swapped - expect["J_Da"] - expect["J_Dm"]) > 1e-3 * scale


def test_a_claimed_infeasibility_at_a_feasible_iterate_is_solved_again(topt: Topt) -> None:
    """Experiment trial 52 (random_pairs(PaperHill(), 200, 0)[52]): IPOPT stops m2 with
    Infeasible_Problem_Detected at an iterate that meets every constraint (1.8e-12)."""
    start = (-0.9354789108308297, 0.030253539180481737)
    goal = (0.15573763048874767, 1.2075210335844981)
    res = topt.solve(start, goal, topt_preset("m2"))
    assert res.feasible, res.solver_status
    earlier = res.stats["earlier_solves"]
    assert [e["status"] for e in earlier] == ["infeasible"]
    assert res.plan.meta["init"] == "feasible iterate of a claimed infeasibility"
    assert res.iterations > earlier[0]["iterations"]  # both solves' effort is counted
