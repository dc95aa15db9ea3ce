"""Curvature cells, certificates and path-wise contraction (Lemma 2 made exact).

The paper hill's cells are checked against its closed form det H = cos u (2 u sin u - cos u),
u = x (1 + y); grid hills against a bowl and a saddle solved by hand; path_max_D_m against
an independent dense check (DOP853 at rtol 1e-12, finite-difference Jacobians, eigvalsh).
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from convnav.cli import main
from convnav.contraction import certify, curvature_cells
from convnav.controller import power_field
from convnav.divergence import contracting_headings, divergence_heading
from convnav.grid_hill import GridHill
from convnav.methods import plan_method
from convnav.plan import Plan, Segments
from convnav.planners.presets import rrt_preset
from convnav.planners.search import plan_rrt
from convnav.simulate import simulate
from convnav.topt import Topt
from convnav.topt.presets import topt_preset
from convnav.topt.result import Status
from tests.problems import PAPER

CROSS = ((0.547847, 0.50542), (-0.920853, 2.34476))  # trial 0: start and goal in other cells
SAME = ((1.520392485216279, 0.5569785888211304),
        (1.249341592445016, 0.7045702658368145))  # trial 87: one cell


def _paper_bands() -> np.ndarray:
    """The roots of cos u (2 u sin u - cos u) for u = x (1 + y) over the paper map."""
    f = lambda u: np.cos(u) * (2 * u * np.sin(u) - np.cos(u))  # noqa: E731
    u = np.linspace(-7.0, 7.0, 140001)
    v = f(u)
    idx = np.flatnonzero(np.sign(v[:-1]) != np.sign(v[1:]))
    return np.array([brentq(f, u[i], u[i + 1]) for i in idx])


def test_paper_cells_are_the_closed_form_bands() -> None:
    cells = curvature_cells(PAPER)
    roots = _paper_bands()
    gx, gy = np.meshgrid(cells.x, cells.y)
    u = gx * (1 + gy)
    band = np.searchsorted(roots, u)
    clear = np.min(np.abs(u[..., None] - roots), axis=-1) > 0.02  # off the zero curves
    pairs = {(int(b), int(c)) for b, c in zip(band[clear], cells.labels[clear], strict=True)}
    # One cell per band and one band per cell: the lattice's labelling is the closed form's.
    assert len({b for b, _ in pairs}) == len(pairs) == len({c for _, c in pairs})
    assert cells.n_cells == len(np.unique(band)) == 11
    # Each cell's sign is the sign of det H in its band.
    f_mid = {int(b): np.sign(np.cos(x) * (2 * x * np.sin(x) - np.cos(x)))
             for b, x in zip(band[clear], u[clear], strict=True)}
    for b, c in pairs:
        assert cells.cell_sign[c] == f_mid[b]
    # Point lookups away from the curves agree with the bands, everywhere on the map.
    rng = np.random.default_rng(0)
    pts = PAPER.domain.sample(rng, 400)
    uu = pts[:, 0] * (1 + pts[:, 1])
    far = np.min(np.abs(uu[:, None] - roots), axis=1) > 0.02
    band_of_cell = {c: b for b, c in pairs}
    for q, b in zip(pts[far], np.searchsorted(roots, uu[far]), strict=True):
        assert band_of_cell[cells.cell_of(PAPER, q)] == b


def _grid(fun) -> GridHill:
    x, y = np.linspace(-1, 1, 41), np.linspace(0, 1, 21)
    gx, gy = np.meshgrid(x, y)
    return GridHill(fun(gx, gy), (-1, 1), (0, 1))


@pytest.mark.parametrize(("fun", "sign"), [
    (lambda x, y: 0.5 * (x**2 + y**2) + 3 * y, 1),  # bowl: K > 0, D_m < 0 needs p < 1
    (lambda x, y: 0.5 * (x**2 - y**2) + 3 * y, -1),  # saddle: K < 0, needs p > 1
])
def test_grid_bowl_and_saddle_have_one_cell_each_with_opposite_powers(fun, sign) -> None:
    hill = _grid(fun)
    cells = curvature_cells(hill)
    assert cells.n_cells == 1 and cells.cell_sign[1] == sign
    start, goal = (-0.8, 0.2), (0.7, 0.8)
    assert certify(hill, start, goal, 0.05, (0.0, 2.0)) is None  # one cell: no proof
    wrong = (1.2, 2.0) if sign > 0 else (0.0, 0.8)
    right = (0.0, 0.8) if sign > 0 else (1.2, 2.0)
    cert = certify(hill, start, goal, 0.05, wrong)
    assert cert is not None and cert.reason == "no_power"
    assert certify(hill, start, goal, 0.05, right) is None
    # Lemma 2 on the hand-solved case: a contracting heading exists exactly for `right`.
    q = np.array([0.1, 0.5])
    assert contracting_headings(hill, q, right[0]).exists
    assert not contracting_headings(hill, q, wrong[0]).exists


def test_cross_cell_pairs_get_a_certificate_at_once(tmp_path: Path, capsys,
                                                     topt: Topt) -> None:
    res = topt.solve(*CROSS, topt_preset("m5"))
    assert res.status is Status.INFEASIBLE and res.certificate is not None
    assert res.certificate.reason == "cross_cell" and res.iterations == 0
    assert res.solve_time_s <= 0.05
    assert "infeasible" in res.solver_status and "curvature" in res.solver_status
    for m in ("m6", "m7"):
        rrt = plan_rrt(PAPER, *CROSS, rrt_preset(m), seed=0)
        assert not rrt.found and rrt.certificate is not None and rrt.iterations == 0
        assert rrt.solve_time_s <= 0.05 and "curvature" in rrt.reason
    # The paper's waypoint check has no certificate: it searches (and may cross cells).
    waypoints = plan_rrt(PAPER, *CROSS, replace(rrt_preset("m6w"), max_iter=200), seed=0)
    assert waypoints.certificate is None and waypoints.iterations == 200
    out = tmp_path / "p.json"
    argv = ["plan", "--method", "m5", "--start", *map(str, CROSS[0]), "--goal",
            *map(str, CROSS[1]), "--out", str(out)]
    capsys.readouterr()
    assert main([*argv, "--json"]) == 1
    obj = json.loads(capsys.readouterr().out)
    assert obj["certificate"]["reason"] == "cross_cell" and obj["solve_time_s"] <= 0.05
    assert main(argv) == 1
    text = capsys.readouterr().out
    assert "infeasible" in text and "curvature" in text and not out.exists()


def test_a_start_whose_cell_needs_p_outside_the_bounds_is_certified(topt: Topt) -> None:
    start, goal = SAME  # K < 0 at the start: D_m < 0 needs p > 1
    cells = curvature_cells(PAPER)
    assert cells.cell_sign[cells.cell_of(PAPER, start)] < 0
    res = topt.solve(start, goal, replace(topt_preset("m5"), p_min=0.0, p_max=0.9))
    assert res.status is Status.INFEASIBLE and res.certificate is not None
    assert res.certificate.reason == "no_power" and res.solve_time_s <= 0.05
    rrt = plan_rrt(PAPER, start, goal, replace(rrt_preset("m6"), p_max=0.9), seed=0)
    assert rrt.certificate is not None and rrt.certificate.reason == "no_power"
    assert plan_rrt(PAPER, start, goal, replace(rrt_preset("m6"), p_min=1.1, max_iter=50),
                    seed=0).certificate is None


def dense_max_dm(plan: Plan, per_segment: int = 400) -> float:
    """Independent check: the nominal by DOP853 at rtol 1e-12, D_m at ``per_segment``
    points of every segment from central-difference Jacobians of the field and eigvalsh."""
    q = np.asarray(plan.start, dtype=float)
    worst = -np.inf
    seg = plan.segments
    h = 1e-6
    for k in range(len(seg)):
        th, p, al = float(seg.theta[k]), float(seg.p[k]), float(seg.alpha[k])
        sol = solve_ivp(lambda _t, z, th=th, p=p, al=al: power_field(PAPER, z, th, p, al),
                        (0.0, float(seg.duration[k])), q, method="DOP853", rtol=1e-12,
                        atol=1e-14, dense_output=True)
        pts = sol.sol(np.linspace(0.0, float(seg.duration[k]), per_segment)).T
        for z in pts:
            w = np.column_stack([(power_field(PAPER, z + e, th, p, al)
                                  - power_field(PAPER, z - e, th, p, al)) / (2 * h)
                                 for e in (np.array([h, 0.0]), np.array([0.0, h]))])
            worst = max(worst, float(np.linalg.eigvalsh(0.5 * (w + w.T))[-1]))
        q = sol.y[:, -1]
    return worst


@pytest.mark.parametrize("method", ["m5", "m6", "m7"])
def test_dm_plans_contract_along_the_whole_path(method: str, topt: Topt) -> None:
    out = plan_method(method, PAPER, *SAME, seed=87, topt=topt)
    assert out.success and out.plan is not None, out.status
    sim = simulate(out.plan, PAPER)
    ref = dense_max_dm(out.plan, per_segment=60 if method == "m5" else 12)
    assert sim.path_contracting and ref < 0.0
    # path_max_D_m is the dense maximum (sampled at least at every integrator step).
    assert sim.path_max_D_m == pytest.approx(ref, rel=1e-4)


def test_a_plan_that_jumps_a_zero_curvature_curve_is_not_path_contracting() -> None:
    # One segment, D_m < 0 at its start (the waypoint check passes), p = 0 for the K > 0
    # cell; it runs on into the neighbouring K < 0 cell, where p = 0 cannot contract.
    start = np.array([0.5, 1.0])
    cells = curvature_cells(PAPER)
    c0 = cells.cell_of(PAPER, start)
    assert cells.cell_sign[c0] > 0
    theta = float(contracting_headings(PAPER, start, 0.0).center)
    alpha = 1e-3
    assert divergence_heading(PAPER, start, theta, 0.0, alpha).maximum < 0.0

    def plan(duration: float) -> Plan:
        return Plan(hill={"kind": "paper"}, start=(0.5, 1.0), goal=(0.6, 1.6),
                    segments=Segments(theta=[theta], p=[0.0], alpha=[alpha],
                                      duration=[duration]))

    inside = simulate(plan(100.0), PAPER)  # stays in the cell: contracting throughout
    assert inside.path_contracting and dense_max_dm(plan(100.0), per_segment=100) < 0.0
    far = simulate(plan(200.0), PAPER, keep_trajectories=True)
    assert far.trajectories is not None
    assert any(cells.cell_of(PAPER, q) != c0 for q in far.trajectories.nominal)
    assert not far.path_contracting and far.path_max_D_m > 0.0
    assert dense_max_dm(plan(200.0), per_segment=200) > 0.0


def test_simulate_json_reports_path_contraction(tmp_path: Path, capsys) -> None:
    out = plan_method("m6", PAPER, *SAME, seed=87)
    assert out.plan is not None
    from convnav.planfile import write_plan

    path = tmp_path / "m6.json"
    write_plan(out.plan, path)
    capsys.readouterr()
    assert main(["simulate", str(path), "--json"]) == 0
    obj = json.loads(capsys.readouterr().out)
    assert obj["path_contracting"] is True and obj["path_max_D_m"] < 0.0


def test_contraction_flag_is_refused_without_dm(tmp_path: Path, capsys) -> None:
    argv = ["plan", "--method", "m2", "--contraction", "path", "--start", "0", "0.5",
            "--goal", "1", "1", "--out", str(tmp_path / "x.json")]
    assert main(argv) == 2
    assert "--contraction" in capsys.readouterr().err


def test_bad_spacing_is_refused() -> None:
    from convnav.errors import InvalidParameterError

    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(InvalidParameterError, match="spacing"):
            curvature_cells(PAPER, spacing=bad)
    with pytest.raises(InvalidParameterError, match="lattice nodes"):
        curvature_cells(PAPER, spacing=1e-4)


def _exact_paper_cross(start: np.ndarray, goal: np.ndarray, eta: float,
                       roots: np.ndarray) -> bool:
    """Exactly: the paper hill's cells are the bands of u = x (1 + y) between consecutive
    roots; the goal square (clipped to the map) meets the start's band iff its u-range
    (bilinear: its corners' extremes) meets the band's open interval."""
    u0 = start[0] * (1 + start[1])
    k = np.searchsorted(roots, u0)
    lo = roots[k - 1] if k > 0 else -np.inf
    hi = roots[k] if k < roots.size else np.inf
    d = PAPER.domain
    xs = np.clip([goal[0] - eta, goal[0] + eta], d.x_min, d.x_max)
    ys = np.clip([goal[1] - eta, goal[1] + eta], d.y_min, d.y_max)
    u = [x * (1 + y) for x in xs for y in ys]
    return not (max(u) > lo and min(u) < hi)


def test_no_certificate_on_the_paper_hill_is_unsound() -> None:
    """4000 random pairs and goal half widths: every cross-cell certificate is checked
    against the exact bands (3310 are issued). The paper's bands are wide, so here the
    nodes-only certificates were sound too (3325 issued, none refuted: measured); the sliver
    test below is the case that tells them apart."""
    roots = _paper_bands()
    cells = curvature_cells(PAPER)
    rng = np.random.default_rng(2027)
    d = PAPER.domain
    issued = unsound = 0
    for _ in range(4000):
        start, goal = d.sample(rng, 2)
        eta = float(rng.uniform(0.003, 0.1))
        cert = certify(PAPER, start, goal, eta, (0.0, 2.0), cells)
        if cert is None or cert.reason != "cross_cell":
            continue
        issued += 1
        unsound += not _exact_paper_cross(start, goal, eta, roots)
    assert issued > 1000 and unsound == 0, (issued, unsound)


def _sliver_hill() -> GridHill:
    """h = x^3 + G(y) + 2 y with G'' = -(y - 0.31)(y - 0.33): separable and polynomial of
    degree <= 5, so the quintic spline reproduces it and det H = 6 x G''(y) exactly. The
    cell {x > 0, 0.31 < y < 0.33} (K > 0) is a thin band."""
    y1, y2 = 0.31, 0.33
    xs, ys = np.linspace(-1, 1, 41), np.linspace(0, 1, 21)
    gx, gy = np.meshgrid(xs, ys)
    g = -(gy**4 / 12 - (y1 + y2) * gy**3 / 6 + y1 * y2 * gy**2 / 2)
    return GridHill(gx**3 + g + 2 * gy, (-1, 1), (0, 1))


def test_a_cell_that_enters_the_goal_square_in_a_sliver_is_not_certified() -> None:
    """The start's band enters the goal square [-0.098, 0.002] x [0.25, 0.35] only as the
    notch (0, 0.002] x (0.31, 0.33): no lattice node, corner, edge midpoint or centre of the
    square lies in it, so a certificate built from those alone claims the goal lies in
    other cells. The band reaches the goal square, so no certificate may be issued."""
    hill = _sliver_hill()
    q = np.array([[0.5, 0.32], [0.001, 0.32], [0.001, 0.3]])
    det = hill.hessian(q)
    dets = det[:, 0, 0] * det[:, 1, 1] - det[:, 0, 1] ** 2
    assert dets[0] > 0 and dets[1] > 0 and dets[2] < 0  # the band, its notch, outside
    cells = curvature_cells(hill, 0.005)  # nodes at multiples of 0.005: none in the notch
    start, goal = (0.5, 0.32), (-0.048, 0.3)
    assert certify(hill, start, goal, 0.05, (0.0, 2.0), cells) is None
    # the lattice's nodes (and the square's corners, edge midpoints and centre) alone
    # would have certified it: the unsound certificate this guards against
    nodes_only = certify(hill, start, goal, 0.05, (0.0, 2.0), replace(cells, reach=None))
    assert nodes_only is not None and nodes_only.reason == "cross_cell"
    # a goal square in the negative region beside the band is certified
    far = certify(hill, start, (0.5, 0.6), 0.05, (0.0, 2.0), cells)
    assert far is not None and far.reason == "cross_cell"
