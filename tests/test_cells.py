"""T-OPT's NLP on a grid hill by cell (``convnav.symbolic.CellHillFunctions``): each cell's
polynomial is the spline ``table`` evaluates, and the NLP differentiated with the cell
records held fixed is the NLP differentiated through CasADi's B-spline node."""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from convnav.discretization import Discretization
from convnav.grid_hill import GridHill
from convnav.spline import UniformSpline
from convnav.symbolic import cell_functions, symbolic_height
from convnav.topt.nlp import ToptNlp
from convnav.topt.presets import topt_preset


def _heights(shape: tuple[int, int], seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:shape[0], 0:shape[1]]
    return np.sin(0.7 * x) * np.cos(0.4 * y) + 0.3 * y + 0.05 * rng.standard_normal(x.shape)


@pytest.mark.parametrize(("degree", "shape"), [(3, (9, 12)), (5, (9, 12)), (5, (2, 7))])
def test_each_cell_polynomial_is_the_spline(degree: int, shape: tuple[int, int]) -> None:
    """h and its derivatives to third order from ``patch_height`` of ``cell_lookup``, by
    CasADi's AD, equal ``table`` inside, on knots and beyond every edge."""
    sp = UniformSpline(_heights(shape, degree), -1.0, 0.3, 2.0, 0.45, degree=degree)
    q = ca.SX.sym("q", 2)
    h = sp.patch_height(q, sp.cell_lookup()(q))
    g = ca.gradient(h, q)
    hess = ca.jacobian(g, q)
    third = ca.jacobian(ca.vec(hess), q)
    fun = ca.Function("f", [q], [h, g, hess, third])
    rng = np.random.default_rng(2)
    hi = np.array([-1.0 + 0.3 * (shape[1] - 1), 2.0 + 0.45 * (shape[0] - 1)])
    pts = np.concatenate([rng.uniform([-1.6, 1.4], hi + 0.6, (150, 2)),
                          [[-1.0, 2.0], [-0.4, 2.9], hi, [0.2, 2.45]]])
    for p in pts:
        h_, g_, hs_, t_ = (np.asarray(v, dtype=float) for v in fun(p))
        t = sp.table(p, 3)  # t[b, a] = d^(a+b) h / dx^a dy^b
        got = [h_.item(), *g_.ravel(), hs_[0, 0], hs_[0, 1], hs_[1, 1],
               t_[0, 0], t_[0, 1], t_[1, 1], t_[3, 1]]
        want = [t[0, 0], t[0, 1], t[1, 0], t[0, 2], t[1, 1], t[2, 0],
                t[0, 3], t[1, 2], t[2, 1], t[3, 0]]
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10)


class _ThroughTheSplineNode:
    """The reference: grad h and H by AD through CasADi's B-spline node (``symbolic_height``)."""

    def __init__(self, hill: GridHill) -> None:
        q = ca.SX.sym("q", 2)
        g = ca.gradient(symbolic_height(hill)(q), q)
        self.grad = ca.Function("g", [q], [g])
        self.grad_hess = ca.Function("gh", [q], [g, ca.jacobian(g, q)])


def _hill() -> GridHill:
    return GridHill(_heights((8, 10), 0), x_range=(-2.0, 2.0), y_range=(0.0, 2.5))


@pytest.mark.parametrize("preset", ["m1", "m8"])
def test_the_nlp_by_cell_is_the_nlp_through_the_spline(preset: str) -> None:
    """The constraints, their Jacobian and the Lagrangian's Hessian of the NLP built by
    cell (derivatives with the records fixed, then the lookups substituted) equal those of
    the NLP differentiated through the B-spline node, at random points of the map."""
    hill = _hill()
    options = replace(topt_preset(preset), grid=Discretization(n=6, dt=200.0),
                      min_slope=0.02, max_slope=2.0)
    cells = cell_functions(hill)
    assert cells is not None
    by_cell, plain = ToptNlp(cells, options), ToptNlp(_ThroughTheSplineNode(hill), options)  # type: ignore[arg-type]
    assert by_cell.derivatives is not None and plain.derivatives is None
    assert len(cells[0].symbols) == len(cells[1].records) > 0
    rng = np.random.default_rng(3)
    prm = plain.parameters(options)
    for _ in range(5):
        w = rng.uniform(0.0, 1.0, plain.nw)  # z_i = (x, y, T vx, T vy, p), then slacks
        z = w[: 5 * plain.n]
        z[0::5] = rng.uniform(-1.9, 1.9, plain.n)
        z[1::5] = rng.uniform(0.1, 2.4, plain.n)
        z[2::5], z[3::5] = (rng.normal(0.0, 0.5, plain.n) for _ in range(2))
        lam = rng.standard_normal(plain.lbg.size)
        for name in ("f_g", "f_terms"):
            np.testing.assert_allclose(np.asarray(getattr(by_cell, name)(w, prm)),
                                       np.asarray(getattr(plain, name)(w, prm)),
                                       rtol=1e-9, atol=1e-9)
        for a, b in zip(by_cell.f_jac_g(w, prm), plain.f_jac_g(w, prm), strict=True):
            np.testing.assert_allclose(np.asarray(ca.densify(a)),
                                       np.asarray(ca.densify(b)), rtol=1e-8, atol=1e-8)
        np.testing.assert_allclose(
            np.asarray(ca.densify(by_cell.hess_lagrangian(w, prm, lam))),
            np.asarray(ca.densify(plain.hess_lagrangian(w, prm, lam))), rtol=1e-7, atol=1e-7)


def test_a_grid_beyond_the_record_bound_goes_through_the_spline_node(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A grid with more cells than MAX_CELL_RECORDS gets no by-cell NLP (its table would
    cost ~1.2 kB a cell), and T-OPT on it still plans, through the B-spline node."""
    import convnav.symbolic as sym
    from convnav.topt import Topt

    hill = _hill()
    ny, nx = hill.spline.shape
    assert cell_functions(hill) is not None
    monkeypatch.setattr(sym, "MAX_CELL_RECORDS", (ny - 1) * (nx - 1) - 1)
    assert cell_functions(hill) is None
    options = replace(topt_preset("m1"), grid=Discretization(n=6, dt=200.0))
    solver = Topt(hill)
    res = solver.solve((-1.0, 0.8), (-0.6, 1.0), options)
    built = list(solver._nlps.values())
    assert built and all(nlp.derivatives is None for nlp in built)
    assert res.feasible, res.solver_status
