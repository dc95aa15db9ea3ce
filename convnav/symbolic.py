"""CasADi forms of the hill and the power controller, shared by T-OPT and the RRT kernels.

One symbolic definition serves every compiled path: T-OPT's NLP (IPOPT differentiates it;
SLSQP and SCP call CasADi functions built from it) and the RRT inner loop
(``convnav.planners.compiled``). Nothing is differentiated numerically. The formulas that
numpy evaluates too (the divergences from a Jacobian, the rotation, RK4) come from
``convnav.formulas``, so the two paths share one definition each.

Velocity form (see ``convnav.divergence``): at waypoint i with g_i = grad h(q_i),

    W_i = M(v_i, g_i) (I / |g_i|^2 - p_i g_i g_i^T / |g_i|^4) H(q_i),

and during segment i the controller's field anywhere is

    f(q) = M(v_i, g_i) g(q) |g(q)|^(-p_i) / |g_i|^(2 - p_i),

which equals v_i at q_i.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

import casadi as ca

from convnav.errors import InvalidParameterError
from convnav.formulas import rk4, rotate, symmetric_entries
from convnav.grid_hill import GridHill
from convnav.hill import Hill, PaperHill

Sym = Any  # casadi.SX


def symbolic_height(hill: Hill) -> Callable[[Sym], Sym]:
    """h as a CasADi expression of q (2,), for the hills convnav knows symbolically."""
    if isinstance(hill, PaperHill):
        return lambda q: 3.0 * q[1] + ca.sin(q[0] + q[0] * q[1])
    if isinstance(hill, GridHill):
        # the very surface the simulator evaluates (same knots and coefficients), called
        # as a function from the SX graphs (a B-spline node cannot be inlined into SX)
        f = hill.spline.casadi_function()
        return lambda q: f.call([q], False, True)[0]
    custom = getattr(hill, "casadi_height", None)
    if callable(custom):
        return lambda q: custom(q)
    raise InvalidParameterError(
        f"T-OPT and the RRT kernels need a hill they can differentiate symbolically (paper, "
        f"grid, or one with a `casadi_height(q)` method); got {type(hill).__name__}"
    )


class HillFunctions:
    """CasADi functions of one hill: ``grad(q)`` -> g (2,), ``grad_hess(q)`` -> (g, H)."""

    def __init__(self, hill: Hill) -> None:
        q = ca.SX.sym("q", 2)
        h = symbolic_height(hill)(q)
        g = ca.gradient(h, q)
        hs = ca.jacobian(g, q)
        self.grad = ca.Function("grad_h", [q], [g])
        self.grad_hess = ca.Function("grad_hess_h", [q], [g, hs])


class CellHillFunctions:
    """HillFunctions of a grid hill (or its map-units form) for T-OPT's NLP, by cell. With
    ``symbolic`` each evaluation's cell record (``UniformSpline.cell_lookup``: the cell's
    polynomial coefficients and index) is a fresh symbol (``symbols``), so that h is a
    polynomial of q with the record fixed; without, it is the lookup at q (``records``,
    in the same order when the same expressions are built). The NLP differentiates the
    symbolic form, which is exact (a record is constant on its cell), and evaluates the
    result at the records of the other: AD never goes through a B-spline node, whose
    second and third derivatives cost 20-50x the paper hill's per point."""

    def __init__(self, hill: Hill, *, symbolic: bool) -> None:
        factor = float(getattr(hill, "factor", 1.0))
        inner = getattr(hill, "inner", hill)
        if not isinstance(inner, GridHill):
            raise InvalidParameterError(f"cell functions need a grid hill, got {inner!r}")
        spline = inner.spline
        self.size = spline.cell_size
        q, c = ca.SX.sym("q", 2), ca.SX.sym("c", self.size)
        h = spline.patch_height(q * factor, c) / factor
        g = ca.gradient(h, q)
        self._grad = ca.Function("grad_cell", [q, c], [g])
        self._grad_hess = ca.Function("grad_hess_cell", [q, c], [g, ca.jacobian(g, q)])
        self._lookup = spline.cell_lookup()
        self._factor = factor
        self.symbolic = symbolic
        self.symbols: list[Sym] = []
        self.records: list[Sym] = []

    def _record(self, q: Sym) -> Sym:
        if self.symbolic:
            self.symbols.append(ca.SX.sym(f"cell{len(self.symbols)}", self.size))
            return self.symbols[-1]
        self.records.append(self._lookup(q * self._factor))
        return self.records[-1]

    def grad(self, q: Sym) -> Sym:
        """grad h at q (SX), in the cell of a new record."""
        return self._grad(q, self._record(q))

    def grad_hess(self, q: Sym) -> tuple[Sym, Sym]:
        """(grad h, Hessian) at q (SX), in the cell of a new record."""
        g, hs = self._grad_hess(q, self._record(q))
        return g, hs


class HillCalls(Protocol):
    """What the formulas below call: the gradient, and the gradient with the Hessian."""

    def grad(self, q: Sym) -> Sym:
        """grad h at q (2,)."""

    def grad_hess(self, q: Sym) -> Any:
        """(grad h, Hessian of h) at q."""


AnyHillFunctions = HillFunctions | CellHillFunctions | HillCalls


# Grid cells above which T-OPT's NLP is not built by cell: its table of cell records costs
# ~1.2 kB a cell to build (a 1500 x 1500 DEM: 2.7 GB and 44 s on the 2-core machine), while
# the B-spline node needs the coefficients alone (2.36x the time per iteration on the
# Jacksboro crop, benchmarks/results_topt_cells.txt). 1e6 cells: about 1.2 GB.
MAX_CELL_RECORDS = 1_000_000


def cell_functions(hill: Hill) -> tuple[CellHillFunctions, CellHillFunctions] | None:
    """The symbolic and the lookup CellHillFunctions of a grid hill or its map-units form;
    None for other hills and for grids of more than MAX_CELL_RECORDS cells (the NLP then
    goes through the B-spline node, ``HillFunctions``)."""
    inner = getattr(hill, "inner", hill)
    if not isinstance(inner, GridHill):
        return None
    ny, nx = inner.spline.shape
    if (ny - 1) * (nx - 1) > MAX_CELL_RECORDS:
        return None
    return CellHillFunctions(hill, symbolic=True), CellHillFunctions(hill, symbolic=False)


def rotation_matrix(theta: Sym) -> Sym:
    """R(theta) as a 2 x 2 CasADi matrix."""
    c, s = ca.cos(theta), ca.sin(theta)
    return ca.vertcat(ca.horzcat(c, -s), ca.horzcat(s, c))


def m_matrix(v: Sym, g: Sym) -> Sym:
    """M(v, g) = [[v.g, -(g x v)], [g x v, v.g]] = |v| |g| R(theta)."""
    dot = v[0] * g[0] + v[1] * g[1]
    crs = g[0] * v[1] - g[1] * v[0]
    return ca.vertcat(ca.horzcat(dot, -crs), ca.horzcat(crs, dot))


def velocity_jacobian(fun: AnyHillFunctions, q: Sym, v: Sym, p: Sym) -> Sym:
    """W(q, v, p) = df/dq of the controller whose velocity at q is v (2 x 2)."""
    g, hs = fun.grad_hess(q)
    s = ca.dot(g, g)
    n = ca.SX.eye(2) / s - p * (g @ g.T) / s**2
    return m_matrix(v, g) @ n @ hs


def unit_speed_jacobian(fun: AnyHillFunctions, q: Sym, theta: Sym, p: Sym) -> Sym:
    """W of the action (theta, p) at unit speed, alpha |g|^(1-p) = 1:
    W = R(theta) (I - p g g^T / |g|^2) H / |g| [1 / plan unit]."""
    g, hs = fun.grad_hess(q)
    s2 = ca.dot(g, g)
    return rotation_matrix(theta) @ (ca.SX.eye(2) - p * (g @ g.T) / s2) @ hs / ca.sqrt(s2)


def sym_entries(w: Sym) -> tuple[Sym, Sym, Sym]:
    """(a, b, c) of F = (W + W^T) / 2."""
    return symmetric_entries(w[0, 0], w[0, 1], w[1, 0], w[1, 1])


def segment_flow(
    fun: AnyHillFunctions, q: Sym, v: Sym, p: Sym, dt: float, substeps: int
) -> Sym:
    """q(dt) under segment i's controller from q, by ``substeps`` classical RK4 steps."""
    return segment_substeps(fun, q, v, p, dt, substeps)[-1]


def segment_field(fun: AnyHillFunctions, q: Sym, v: Sym, p: Sym) -> Sym:
    """m = M(v, g(q)) |g(q)|^(p - 2), so that segment i's field is f(z) = m g(z) |g(z)|^-p
    (alpha R(theta) = m: the heading and speed fixed by the velocity v at q)."""
    g0 = fun.grad(q)
    return m_matrix(v, g0) / ca.dot(g0, g0) ** (1.0 - 0.5 * p)


def segment_substeps(
    fun: AnyHillFunctions, q: Sym, v: Sym, p: Sym, dt: float, substeps: int
) -> list[Sym]:
    """The states after each of the ``substeps`` RK4 steps of segment i's controller from
    q over dt (the last is q(dt))."""
    return substeps_with_error(fun, q, v, p, dt, substeps)[0]


def substeps_with_error(
    fun: AnyHillFunctions, q: Sym, v: Sym, p: Sym, dt: float, substeps: int
) -> tuple[list[Sym], Sym]:
    """``segment_substeps``' states, and the sum over its RK4 steps of the squared local
    error estimate of the embedded third-order pair: (h/6)^2 |k4 - f(z_next)|^2, the
    difference from y + h/6 (k1 + 2 k2 + 2 k3 + f(z_next)), which is of order 3. f(z_next)
    is the next step's k1, so the estimate costs one field evaluation per segment. The
    states are those of ``formulas.rk4``, operation for operation."""
    m = segment_field(fun, q, v, p)

    def f(z: Sym) -> Sym:
        g = fun.grad(z)
        return m @ g * ca.dot(g, g) ** (-0.5 * p)

    h = dt / substeps
    out, z, k1, err = [], q, f(q), 0.0
    for _ in range(substeps):
        k2 = f(z + 0.5 * h * k1)
        k3 = f(z + 0.5 * h * k2)
        k4 = f(z + h * k3)
        z = z + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        out.append(z)
        k1 = f(z)
        err = err + (h / 6.0) ** 2 * ca.sumsqr(k4 - k1)
    return out, err


def transition_function(fun: AnyHillFunctions, dt: float, substeps: int) -> ca.Function:
    """(q, m (2 x 2), p) -> J = d q(dt) / d q(0) of segment i's RK4 map with its controller
    m = alpha R(theta) held fixed (``segment_field``): the discrete variational equation,
    whose product over the segments is the plan's state transition matrix Phi."""
    z0, m, p = ca.SX.sym("z0", 2), ca.SX.sym("m", 2, 2), ca.SX.sym("p")

    def f(z: Sym) -> tuple[Sym, float]:
        g = fun.grad(z)
        return m @ g * ca.dot(g, g) ** (-0.5 * p), 0.0

    end = rk4(f, z0, dt / substeps, substeps)[0]
    return ca.Function("transition", [z0, m, p], [ca.jacobian(end, z0)])


def segment_jacobian(fun: AnyHillFunctions, m: Sym, z: Sym, p: Sym) -> tuple[Sym, Sym]:
    """W = df/dq at z of the segment field f = m g |g|^-p (``segment_field``), and the
    speed |f(z)|."""
    g, hs = fun.grad_hess(z)
    s = ca.dot(g, g)
    scale = s ** (-0.5 * p)
    w = m @ (ca.SX.eye(2) - p * (g @ g.T) / s) @ hs * scale
    vel = m @ g * scale
    return w, ca.sqrt(ca.sumsqr(vel))


def arc_flow(fun: AnyHillFunctions, q: Sym, theta: Sym, p: Sym, length: Sym,
             substeps: int) -> tuple[Sym, Sym]:
    """The action (theta, p) from q by arc length: dq/ds = R(theta) g / |g| for ``length``
    plan units (RK4, ``substeps`` steps), and I = int |g|^(p - 1) ds on the way
    (``convnav.planners.propagate`` is the numpy form)."""
    return rk4(arc_field(fun, ca.cos(theta), ca.sin(theta), p), q, length / substeps,
               substeps)


def arc_field(fun: AnyHillFunctions, c: Sym, s: Sym, p: Sym
              ) -> Callable[[Sym], tuple[Sym, Sym]]:
    """``arc_flow``'s right-hand side, given cos and sin of theta: z -> (R(theta) g / |g|,
    |g|^(p - 1))."""

    def f(z: Sym) -> tuple[Sym, Sym]:
        g = fun.grad(z)
        n = ca.sqrt(ca.dot(g, g))
        x, y = rotate(c, s, g[0] / n, g[1] / n)
        return ca.vertcat(x, y), n ** (p - 1.0)

    return f
