"""A height grid as a smooth surface: a tensor-product B-spline on the grid's own nodes.

The surface is h(x, y) = sum_ij c_ij B((x - x_i) / dx) B((y - y_j) / dy), with B the
centred cardinal B-spline of odd degree k (3: C2, 5: C4) on uniform knots through the grid
nodes and (k - 1) / 2 nodes beyond each edge. It interpolates every height. The
coefficients come from one banded solve per axis (``scipy.interpolate.make_interp_spline``
on those knots, O(cells)), with the (k - 1) / 2 end conditions per edge taken from the data:
the first and (for k = 5) second derivative of the polynomial of degree k through the
last k + 1 heights, so that an edge keeps its slope and curvature (no artificial flat rim,
as a mirror boundary would make). Beyond the last node the edge pieces continue.

Evaluation is vectorized over points and gives the height and every derivative up to
third order in one pass: per point, the k + 1 basis values (and their derivatives) per
axis and the (k + 1) x (k + 1) coefficient patch, so its cost is independent of the
grid's size. The same surface is available to CasADi (``casadi_function``) as a B-spline
on the same knots and coefficients, so T-OPT, the RRT kernels and the simulator all see
exactly one surface.
"""

from __future__ import annotations

import math
import threading
from functools import cache
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from convnav.errors import HillError

FloatArray = NDArray[np.float64]
MAX_BUFFERS = 64  # point-count buffers of the compiled evaluator kept per spline
ORDERS = ((0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2), (3, 0), (2, 1), (1, 2), (0, 3))


@cache
def _pieces(k: int) -> FloatArray:
    """The k + 1 polynomial pieces of the cardinal B-spline of degree k on knots 0 .. k + 1,
    as power-basis coefficients in t in [0, 1): row j is the piece on [j, j + 1)."""
    from scipy.interpolate import BSpline

    b = BSpline.basis_element(np.arange(k + 2, dtype=float), extrapolate=False)
    t = (np.arange(k + 1) + 0.5) / (k + 1)
    vander = np.vander(t, k + 1, increasing=True)
    rows = [np.linalg.solve(vander, np.nan_to_num(b(j + t))) for j in range(k + 1)]
    return np.asarray(rows)


@cache
def _derivative_matrices(k: int) -> FloatArray:
    """D[d] (k + 1, k + 1): the power-basis coefficients of the d-th derivative of each
    basis offset r = 0 .. k (offset r uses piece k - r), for d = 0 .. 3."""
    pieces = _pieces(k)[::-1]  # offset r -> piece k - r
    out = np.zeros((4, k + 1, k + 1))
    for d in range(4):
        for r in range(k + 1):
            c = pieces[r]
            for _ in range(d):
                c = np.polynomial.polynomial.polyder(c)
            out[d, r, : c.size] = c
    return out


@cache
def _stacked(k: int, orders: int) -> FloatArray:
    """The derivative matrices for orders 0 .. orders - 1 side by side, (k + 1, orders (k + 1)):
    the power basis (n, k + 1) times this gives every basis value and derivative."""
    d = _derivative_matrices(k)[:orders]  # (orders, r, c)
    return np.ascontiguousarray(np.transpose(d, (2, 0, 1)).reshape(k + 1, -1))


def _basis(t: FloatArray, k: int, orders: int) -> FloatArray:
    """Basis values at fractional offsets t (n,) for derivative orders 0 .. orders - 1:
    shape (n, orders, k + 1), in index units."""
    powers = t[:, None] ** np.arange(k + 1)  # (n, k + 1)
    return (powers @ _stacked(k, orders)).reshape(t.size, orders, k + 1)


def _end_derivatives(z: FloatArray, k: int) -> tuple[FloatArray, FloatArray]:
    """(first, second) derivatives in index units at index 0 of each column of z (n, m), of
    the polynomial of degree min(k, n - 1) through the first heights."""
    d = min(k, z.shape[0] - 1)
    x = np.arange(d + 1, dtype=float)
    a = np.linalg.solve(np.vander(x, d + 1, increasing=True), z[: d + 1])
    second = 2.0 * a[2] if d >= 2 else np.zeros(z.shape[1])
    return a[1], second


def _interpolate(z: FloatArray, k: int, axis: int) -> FloatArray:
    """B-spline coefficients along ``axis`` on uniform knots through the nodes and
    (k - 1) / 2 beyond each end (n + k - 1 per line), interpolating z, with end conditions
    from the data (module docstring)."""
    from scipy.interpolate import make_interp_spline

    lines = np.moveaxis(z, axis, 0).reshape(z.shape[axis], -1)
    n = lines.shape[0]
    x = np.arange(n, dtype=float)
    knots = np.arange(-k, n + k, dtype=float)
    d1l, d2l = _end_derivatives(lines, k)
    d1r, d2r = _end_derivatives(lines[::-1], k)
    left, right = [(1, d1l)], [(1, -d1r)]
    if k == 5:
        left.append((2, d2l))
        right.append((2, d2r))
    c = make_interp_spline(x, lines, k=k, t=knots, bc_type=(left, right)).c
    shape = list(np.moveaxis(z, axis, 0).shape)
    shape[0] = c.shape[0]
    return np.ascontiguousarray(np.moveaxis(c.reshape(shape), 0, axis))


class UniformSpline:
    """The B-spline surface of a regular grid (see the module docstring).

    ``heights`` (ny, nx): rows along y, columns along x; node (j, i) is at
    (x0 + i dx, y0 + j dy). ``degree`` 3 or 5.
    """

    def __init__(self, heights: ArrayLike, x0: float, dx: float, y0: float, dy: float,
                 degree: int = 5) -> None:
        z = np.asarray(heights, dtype=float)
        if degree not in (3, 5):
            raise HillError(f"spline `degree` must be 3 or 5, got {degree!r}")
        self.degree = degree
        self.x0, self.dx, self.y0, self.dy = float(x0), float(dx), float(y0), float(dy)
        self.shape = z.shape
        self.pad = (degree - 1) // 2  # coefficients beyond the first node, per side
        self.coef = _interpolate(_interpolate(z, degree, axis=1), degree, axis=0)
        self._flat = self.coef.ravel()
        r = np.arange(degree + 1)
        self._offsets = (r[:, None] * self.coef.shape[1] + r[None, :]).ravel()[None, :]
        self._origin = np.array([self.x0, self.y0])
        self._step = np.array([self.dx, self.dy])
        self._exponents = np.arange(degree + 1)
        # the first interval index m the coefficients cover, per axis (x, y)
        self._m_low = 0
        self._m_high = np.array([z.shape[1], z.shape[0]]) - 2
        oy, ox = np.mgrid[0:4, 0:4]
        self._scale = 1.0 / (self.dx**ox * self.dy**oy)
        self._maxima: dict[tuple[int, int], FloatArray] | None = None
        self._attach_compiled()

    def _attach_compiled(self) -> None:
        """The compiled table and right-hand side (``convnav.cspline``), or None for numpy."""
        from convnav.cspline import compiled_functions

        functions = compiled_functions(self.degree)
        self._ctable: Any = None if functions is None else functions[0]
        self._crhs: Any = None if functions is None else functions[1]
        self._cargs: dict[int, tuple[Any, ...]] = {}
        self._cbuffers: dict[tuple[int, int, int], tuple[Any, ...]] = {}

    def __getstate__(self) -> dict[str, Any]:
        """Without the compiled functions' pointers (``__setstate__`` loads its own)."""
        state = dict(self.__dict__)
        for name in ("_ctable", "_crhs", "_cargs", "_cbuffers"):
            state.pop(name, None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._attach_compiled()

    # -- numpy -----------------------------------------------------------------------------
    def table(self, q: ArrayLike, max_order: int = 2) -> FloatArray:
        """T[..., b, a] = d^(a+b) h / dx^a dy^b at points q (..., 2) for a, b <= max_order
        (<= 3); entries with a + b > max_order are products of lower-order factors, not
        derivatives, and must not be read. Shape (..., max_order + 1, max_order + 1)."""
        a = np.asarray(q, dtype=float)
        flat = a.reshape(-1, 2)
        if self._ctable is not None:
            return self._compiled_table(flat, max_order).reshape(*a.shape[:-1], max_order + 1,
                                                                 max_order + 1)
        if flat.shape[0] == 1 and np.all(np.isfinite(flat)):
            return self._table_one(flat[0], max_order).reshape(*a.shape[:-1], max_order + 1,
                                                               max_order + 1)
        k = self.degree
        u = (flat - self._origin) / self._step  # node coordinates (n, 2)
        m = np.clip(np.floor(u), self._m_low, self._m_high)
        t = u - m
        start = m.astype(np.intp) + (self.pad - (k - 1) // 2)
        orders = max_order + 1
        powers = t[:, :, None] ** self._exponents  # (n, 2, k + 1)
        basis = (powers @ _stacked(k, orders)).reshape(-1, 2, orders, k + 1)
        index = start[:, 1] * self.coef.shape[1] + start[:, 0]
        patch = self._flat[index[:, None] + self._offsets].reshape(-1, k + 1, k + 1)
        rows = basis[:, 1] @ patch  # (n, y-order, x-node): y contracted
        out = rows @ np.swapaxes(basis[:, 0], 1, 2)  # (n, y-order, x-order)
        out *= self._scale[:orders, :orders]
        return out.reshape(*a.shape[:-1], orders, orders)

    def _table_one(self, p: FloatArray, max_order: int) -> FloatArray:
        """``table`` at one point, with the same sums on 2-D arrays: an integrator's single
        nominal state costs a tenth of the batched path's array bookkeeping there."""
        k, orders = self.degree, max_order + 1
        ux = (float(p[0]) - self.x0) / self.dx
        uy = (float(p[1]) - self.y0) / self.dy
        mx = min(max(math.floor(ux), self._m_low), int(self._m_high[0]))
        my = min(max(math.floor(uy), self._m_low), int(self._m_high[1]))
        stacked = _stacked(k, orders)
        bx = ((ux - mx) ** self._exponents @ stacked).reshape(orders, k + 1)
        by = ((uy - my) ** self._exponents @ stacked).reshape(orders, k + 1)
        out = by @ self.coef[my:my + k + 1, mx:mx + k + 1] @ bx.T
        out *= self._scale[:orders, :orders]
        return out

    def _constant_args(self, orders: int) -> tuple[Any, ...]:
        """The C functions' constant arguments for ``orders`` derivative orders, built once:
        (kept arrays, coef, ncx, origin, step, high, orders, sx, sy)."""
        args = self._cargs.get(orders)
        if args is None:
            import ctypes

            k = self.degree
            s = _stacked(k, orders).reshape(k + 1, orders, k + 1)
            sx = np.ascontiguousarray(s / self.dx ** np.arange(orders)[None, :, None])
            sy = np.ascontiguousarray(s / self.dy ** np.arange(orders)[None, :, None])
            keep = (self._flat, self._origin.copy(), self._step.copy(),
                    self._m_high.astype(float), sx, sy)
            ptr = [ctypes.c_void_p(x.ctypes.data) for x in keep]
            args = (keep, ptr[0], ctypes.c_long(self.coef.shape[1]), *ptr[1:4],
                    ctypes.c_long(orders), *ptr[4:])
            self._cargs[orders] = args
        return args

    def compiled_rhs(self, live: NDArray[np.bool_], ctl: tuple[float, ...]) -> Any:
        """The simulator's compiled right-hand side for one segment on this surface
        (``convnav.cspline.SegmentRhs``), or None without the compiled evaluator."""
        if self._crhs is None:
            return None
        from convnav.cspline import SegmentRhs

        args = self._constant_args(3)
        return SegmentRhs(self._crhs, (*args[1:6], *args[7:]), live, ctl)

    def _compiled_table(self, flat: FloatArray, max_order: int) -> FloatArray:
        """``table`` by the C loop of ``convnav.cspline`` (same basis matrices and sums).

        The points are copied into, and the table computed in, buffers kept per thread and
        shape with their addresses (taking an array's address costs as much as the loop
        does for an integrator's 41 points); the caller gets a copy of the table."""
        orders = max_order + 1
        args = self._constant_args(orders)
        n = flat.shape[0]
        key = (threading.get_ident(), n, orders)
        buffers = self._cbuffers.get(key)
        if buffers is None:
            if len(self._cbuffers) >= MAX_BUFFERS:
                self._cbuffers.clear()
            points, table = np.empty((n, 2)), np.empty((n, orders, orders))
            buffers = (points, table, points.ctypes.data, table.ctypes.data)
            self._cbuffers[key] = buffers
        points, table, at_points, at_table = buffers
        points[...] = flat
        _, coef, ncx, origin, step, high, o_, sx, sy = args
        self._ctable(coef, ncx, at_points, n, origin, step, high, o_, sx, sy, at_table)
        return table.copy()

    def derivatives(self, q: ArrayLike, max_order: int = 2) -> dict[tuple[int, int], FloatArray]:
        """h and its partial derivatives d^(a+b) h / dx^a dy^b with a + b <= max_order
        (<= 3) at points q (..., 2): {(a, b): array (...)}."""
        t = self.table(q, max_order)
        return {(ox, oy): t[..., oy, ox] for ox, oy in ORDERS if ox + oy <= max_order}

    def _cell_maxima(self) -> dict[tuple[int, int], FloatArray]:
        """Per knot interval (my, mx) and derivative order (a, b) of total order 2 or 3: the
        largest |coefficient| of the derivative's spline active on it, scaled to plan units
        (the convex hull property bounds the derivative there by it). Built on first use."""
        if self._maxima is None:
            from numpy.lib.stride_tricks import sliding_window_view

            k = self.degree
            out = {}
            for a, b in ((2, 0), (1, 1), (0, 2), (3, 0), (2, 1), (1, 2), (0, 3)):
                d = np.abs(np.diff(np.diff(self.coef, n=a, axis=1), n=b, axis=0))
                # interval m's active differenced coefficients are m .. m + k - a (one
                # window per knot interval: (ny - 1, nx - 1) of them)
                win = sliding_window_view(d, (k + 1 - b, k + 1 - a)).max(axis=(-2, -1))
                out[(a, b)] = win / (self.dx**a * self.dy**b)
            self._maxima = out
        return self._maxima

    def derivative_bounds(self, lo: ArrayLike, hi: ArrayLike
                          ) -> tuple[FloatArray, FloatArray]:
        """Bounds over boxes [lo, hi] (n, 2) on ||H|| (n,) and on ||dH/dx||, ||dH/dy||
        (n, 2) (Frobenius), from the B-spline convex hull property: a derivative of the
        surface is a spline whose coefficients are differences of the surface's, and on each
        knot interval it lies between the smallest and largest of its active ones
        (``_cell_maxima``). A box must lie on the grid's nodes and span at most two knot
        intervals per axis; for any other the bounds are inf (the proof then splits it)."""
        lo_, hi_ = np.atleast_2d(lo).astype(float), np.atleast_2d(hi).astype(float)
        ny, nx = self.shape
        u0 = (lo_ - self._origin) / self._step
        u1 = (hi_ - self._origin) / self._step
        size = np.array([nx, ny])
        ok = np.all((u0 >= 0) & (u1 <= size - 1), axis=1)
        m0 = np.clip(np.floor(u0), 0, size - 2).astype(np.intp)
        m1 = np.clip(np.floor(u1), 0, size - 2).astype(np.intp)
        ok &= np.all(m1 - m0 <= 1, axis=1)
        mx = self._cell_maxima()

        def top(a: int, b: int) -> FloatArray:
            t = mx[(a, b)]
            return np.maximum.reduce([t[m0[:, 1], m0[:, 0]], t[m0[:, 1], m1[:, 0]],
                                      t[m1[:, 1], m0[:, 0]], t[m1[:, 1], m1[:, 0]]])

        hxx, hxy, hyy = top(2, 0), top(1, 1), top(0, 2)
        txxx, txxy, txyy, tyyy = top(3, 0), top(2, 1), top(1, 2), top(0, 3)
        h = np.sqrt(hxx**2 + 2 * hxy**2 + hyy**2)
        t = np.stack([np.sqrt(txxx**2 + 2 * txxy**2 + txyy**2),
                      np.sqrt(txxy**2 + 2 * txyy**2 + tyyy**2)], axis=-1)
        return np.where(ok, h, np.inf), np.where(ok[:, None], t, np.inf)

    # -- CasADi ----------------------------------------------------------------------------
    def knots(self) -> tuple[list[float], list[float]]:
        """The knot vectors (x, y) of the padded coefficients, in plan units."""
        k = self.degree
        ncy, ncx = self.coef.shape
        shift = self.pad + (k + 1) / 2
        kx = [self.x0 + (j - shift) * self.dx for j in range(ncx + k + 1)]
        ky = [self.y0 + (j - shift) * self.dy for j in range(ncy + k + 1)]
        return kx, ky

    def casadi_function(self, name: str = "h") -> Any:
        """An MX CasADi Function q (2,) -> h(q) on the same knots and coefficients (called
        from SX graphs as a function call, never inlined: ``symbolic_height``)."""
        import casadi as ca

        q = ca.MX.sym("q", 2)
        kx, ky = self.knots()
        expr = ca.bspline(q, ca.DM(self.coef.ravel(order="C")), [kx, ky],
                          [self.degree, self.degree], 1, {})
        return ca.Function(name, [q], [expr])


    # -- CasADi, by cell (T-OPT's NLP) ----------------------------------------------------
    @property
    def cell_size(self) -> int:
        """Entries of a cell's record (``cell_lookup``): its (k + 1)^2 polynomial
        coefficients and its index (m_x, m_y)."""
        return (self.degree + 1) ** 2 + 2

    def power_patches(self) -> FloatArray:
        """P (ny - 1, nx - 1, k + 1, k + 1): on knot interval (m_y, m_x) the surface is
        h = sum_ab P[m_y, m_x, b, a] t_x^a t_y^b with t = (q - origin) / step - m, the same
        pieces ``table`` sums basis by basis, here in the power basis."""
        from numpy.lib.stride_tricks import sliding_window_view

        k = self.degree
        d0 = _derivative_matrices(k)[0]  # B_r(t) = sum_c d0[r, c] t^c
        ny, nx = self.shape
        win = sliding_window_view(self.coef, (k + 1, k + 1))[: ny - 1, : nx - 1]
        return np.einsum("sb,...sr,ra->...ba", d0, win, d0)

    def cell_lookup(self) -> Any:
        """A callable q (SX, 2) -> the record (``cell_size``) of the knot interval that
        ``table`` evaluates at q (the edge intervals beyond the grid): a linear interpolant
        on the cell centres read at clip(floor(u)) + 1/2, so exactly a node's data. It is
        piecewise constant; ``patch_height`` of it is the surface."""
        import casadi as ca

        ny, nx = self.shape
        my, mx = np.mgrid[0:ny - 1, 0:nx - 1].astype(float)
        records = np.concatenate([self.power_patches().reshape(ny - 1, nx - 1, -1),
                                  mx[..., None], my[..., None]], axis=-1)
        centres = [list(np.arange(nx - 1) + 0.5), list(np.arange(ny - 1) + 0.5)]
        for axis, n in ((1, nx), (0, ny)):  # an interpolant needs two nodes per axis
            if n == 2:
                records = np.concatenate([records, records], axis=axis)
                centres[1 - axis] = [0.5, 1.5]
        table = ca.interpolant("cell_record", "linear", centres,
                               np.ascontiguousarray(records).ravel())
        high = (nx - 2, ny - 2)

        def lookup(q: Any) -> Any:
            u = ((q[0] - self.x0) / self.dx, (q[1] - self.y0) / self.dy)
            at = [ca.fmin(ca.fmax(ca.floor(u[i]), 0), high[i]) + 0.5 for i in range(2)]
            return table.call([ca.vertcat(*at)], False, True)[0]

        return lookup

    def patch_height(self, q: Any, c: Any) -> Any:
        """h(q) as the polynomial of the cell whose record (``cell_lookup``) is c, an SX
        expression (Horner's scheme in t_y over rows in t_x)."""
        k = self.degree
        n = (k + 1) ** 2
        tx = (q[0] - self.x0) / self.dx - c[n]
        ty = (q[1] - self.y0) / self.dy - c[n + 1]
        out = 0.0
        for b in range(k, -1, -1):
            row = 0.0
            for a in range(k, -1, -1):
                row = row * tx + c[b * (k + 1) + a]
            out = out * ty + row
        return out


def lattice_size(extent: float, spacing: float) -> int:
    """Nodes of a lattice of ``spacing`` over ``extent`` (both ends included)."""
    return math.ceil(extent / spacing - 1e-9) + 1
