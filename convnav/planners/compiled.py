"""CasADi-compiled kernels for the RRT family's inner loop.

The numpy versions in ``convnav.planners.propagate`` and ``convnav.divergence`` are the
reference (and what the tests compare these with); here the same formulas are built once
per hill as CasADi functions, so one call evaluates all candidates of an iteration without
Python overhead (``benchmarks/rrt.py`` measures the gain):

* ``candidates(q, theta (C,), p (C,), length, sample, bias, box, code)`` -> ends
  (C, 2), I = int |g|^(p-1) ds (C,), D_a and D_m at unit speed (C,), and the selection
  score (C,);
* ``branches(nodes (B, 2), theta (B,), length (B,), powers (3,))`` -> D_a, D_m, the
  path-wise D_m and I of each branch at each of the three powers, (B, 3) each;

The path-wise D_m of an action is the largest D_m of the action's controller at the action's
start, at its RK4 midpoint (the state after the first of the two steps) and at its end: a
zero-curvature curve crossed by the action is caught at its end, where Lemma 2 rules
D_m < 0 out for the action's p.
* ``steer(nodes (B, 2), target)`` -> theta (B,), arc length (B,), residual (B,): Newton on
  (theta, length) through the RK4 flow, with CasADi's exact Jacobian.

The formulas (arc-length flow, unit-speed Jacobian, divergences) come from
``convnav.symbolic`` and ``convnav.formulas``, shared with T-OPT.

By default CasADi evaluates these functions in its virtual machine. With a cache directory
(``kernels_for(hill, c, codegen=DIR)``, ``CompiledKernels(hill, codegen=DIR)`` or the
environment variable ``CONVNAV_RRT_CODEGEN=DIR``) each is generated as C, compiled once
per machine (``convnav.ccache``; ~15 s for one hill's set at -O1 on the 2-core
development machine) and loaded from ``DIR/rrt-<digest>.so``, with the same numbers.
Without a working compiler the search warns once and goes on interpreted.
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from convnav.ccache import RRT_ENV, cache_dir, compiled_library
from convnav.formulas import divergences, rk4_step
from convnav.hill import Hill
from convnav.planners.propagate import SUBSTEPS
from convnav.planners.rrt import Constraint
from convnav.symbolic import (
    HillCalls,
    HillFunctions,
    arc_field,
    arc_flow,
    unit_speed_jacobian,
)

# Newton steps of the compiled steering, from the chord guess: on 3000 random branches of the
# paper hill, 3 steps brought every branch up to 0.025 long (the presets' r) below the 1e-9
# residual that accepts it and 4 every branch up to 0.1; 6 steps cost 1.5x the time of 4.
NEWTON_STEPS = 4
STAR_BRANCH_POWERS = (0.0, 1.0, 2.0)
# How the compiled candidate function reads the constraint (one number of its input):
# none, D_m < 0 at the node, D_a < 0 at the node, D_m < 0 along the action.
KERNEL_CODES = {Constraint.NONE: 0.0, Constraint.DM: 1.0, Constraint.DA: 2.0}
PATH_DM_CODE = 3.0


def kernel_code(constraint: Constraint, path_wise: bool) -> float:
    """The candidate function's constraint code; ``path_wise`` applies to D_m only."""
    if constraint is Constraint.DM and path_wise:
        return PATH_DM_CODE
    return KERNEL_CODES[constraint]
# Branches per compiled steering / branch call (inputs are padded to the next size). 9 fits
# choose-parent's usual call, the rewire_neighbors = 8 nearest neighbours plus the nearest.
STEER_SIZES = (4, 9, 16)


class _Buffered:
    """A one-input, one-output CasADi function called through its buffer interface: the
    input and output live in numpy arrays that the callers write and read in place, so a
    call costs ~10 us instead of ~25 us."""

    def __init__(self, f: ca.Function) -> None:
        self.f = f
        self.x = np.zeros(f.numel_in(0))
        self.y = np.zeros(f.numel_out(0))
        self._buf, self._trigger = f.buffer()
        self._buf.set_arg(0, memoryview(self.x))  # type: ignore[call-arg, arg-type]
        self._buf.set_res(0, memoryview(self.y))  # type: ignore[call-arg, arg-type]

    def run(self) -> NDArray[np.float64]:
        """Evaluate on the input already written into ``self.x``; a copy of the output."""
        self._trigger()
        return self.y.copy()


def _padded(buf: NDArray[np.float64], start: int, values: NDArray[np.float64], size: int,
            pad: float | NDArray[np.float64]) -> int:
    """Write ``values`` (B, ...) into ``buf`` from ``start``, then ``size`` - B copies of
    ``pad`` (one row); returns where the next input begins."""
    n = values.size
    row = n // values.shape[0]
    buf[start: start + n] = values.reshape(-1)
    # the padding rows as a view of buf (a contiguous slice), pad broadcast over them
    buf[start + n: start + size * row].reshape(size - values.shape[0], row)[:] = pad
    return start + size * row


def _unit_divergences(fun: HillCalls, z: ca.SX, th: ca.SX, p: ca.SX) -> tuple[ca.SX, ...]:
    """(D_a, D_m) at z of the action (theta, p) at unit speed."""
    w = unit_speed_jacobian(fun, z, th, p)
    return divergences(w[0, 0], w[0, 1], w[1, 0], w[1, 1])


class _Shared:
    """HillFunctions whose calls at the same point (the same SX object) are made once. An
    SX graph does not merge two calls of a function with the same argument; ``ca.cse``
    would, at a cost that grows with the function's data (a grid hill's coefficients: 14 s
    for one set of kernels on the Jacksboro crop, against 1 s on the paper hill), so the
    kernels share their hill evaluations by construction instead. ``known`` seeds the
    start's gradient and Hessian (inputs of the per-action function, computed once per
    call for all candidates)."""

    def __init__(self, fun: HillFunctions, known: tuple[ca.SX, ca.SX, ca.SX] | None = None
                 ) -> None:
        self._fun = fun
        self._grad: dict[int, tuple[ca.SX, ca.SX]] = {}
        self._both: dict[int, tuple[ca.SX, tuple[ca.SX, ca.SX]]] = {}
        if known is not None:
            z, g, hs = known
            self._both[id(z)] = (z, (g, hs))

    def grad(self, z: ca.SX) -> ca.SX:
        if id(z) in self._both:
            return self._both[id(z)][1][0]
        if id(z) not in self._grad:  # z is kept with its result, so that its id stays its own
            self._grad[id(z)] = (z, self._fun.grad(z))
        return self._grad[id(z)][1]

    def grad_hess(self, z: ca.SX) -> tuple[ca.SX, ca.SX]:
        if id(z) not in self._both:
            g, hs = self._fun.grad_hess(z)
            self._both[id(z)] = (z, (g, hs))
        return self._both[id(z)][1]


def _action(fun: HillFunctions, q: ca.SX, th: ca.SX, powers: ca.SX, a: ca.SX,
            known: tuple[ca.SX, ca.SX] | None = None) -> tuple[ca.SX, ...]:
    """The action (theta, length a) from q at each of ``powers`` (k,): its end (2,), and
    (k,) each of I, D_a and D_m at q, the path-wise D_m, then the smallest and largest
    |grad h|^2 on the way (scalars: the flow does not depend on p), and the squared error
    estimate of the two RK4 steps: the larger of the embedded pair's (``_arc_step``) and the
    step doubling's, |two steps - one step of length a|^2 / 15^2 (three more evaluations of
    the field; the embedded pair alone let actions that pass by a critical point miss their
    node by 20% of their length at an estimate under 1%, on topobathy). The flow and the
    hill's evaluations are built once for all k powers; ``known``: (g, H) at q."""
    shared = _Shared(fun, None if known is None else (q, *known))
    assert SUBSTEPS == 2  # the midpoint below is the state after the first RK4 step
    c, s = ca.cos(th), ca.sin(th)
    mid, i1, e1 = _arc_step(shared, q, c, s, powers, a / 2)
    end, i2, e2 = _arc_step(shared, mid, c, s, powers, a / 2)
    da, dm, dm_path = [], [], []
    for j in range(powers.shape[0]):
        da_j, dm_j = _unit_divergences(shared, q, th, powers[j])
        da.append(da_j)
        dm.append(dm_j)
        dm_path.append(ca.fmax(dm_j, ca.fmax(_unit_divergences(shared, mid, th, powers[j])[1],
                                             _unit_divergences(shared, end, th, powers[j])[1])))
    # the smallest |grad h|^2 on the way (midpoint and end; the start is a node)
    mid2, end2 = ca.sumsqr(shared.grad(mid)), ca.sumsqr(shared.grad(end))
    whole = rk4_step(arc_field(shared, c, s, powers), q, a)[0]  # k1 is the first step's
    doubling = ca.sumsqr(end - whole) / 15.0 ** 2
    return (end, i1 + i2, ca.vertcat(*da), ca.vertcat(*dm), ca.vertcat(*dm_path),
            ca.fmin(mid2, end2), ca.fmax(mid2, end2), ca.fmax(e1 + e2, doubling))


def _arc_step(shared: _Shared, z: ca.SX, c: ca.SX, s: ca.SX, powers: ca.SX, h: ca.SX
              ) -> tuple[ca.SX, ca.SX, ca.SX]:
    """One RK4 step of ``arc_flow`` from z, of length h: the new state, I on the way at each
    power, and the squared local error estimate of the embedded third-order pair,
    (h/6)^2 |k4 - f(z_next)|^2 (``symbolic.substeps_with_error``; f(z_next) is the next
    step's k1, and its gradient is the one ``grad_hess`` gives)."""
    f = arc_field(shared, c, s, powers)
    nxt, integral, k4 = rk4_step(f, z, h)
    shared.grad_hess(nxt)  # first, so that the flow's gradient there is this call's
    return nxt, integral, (h / 6.0) ** 2 * ca.sumsqr(k4 - f(nxt)[0])


ENV = RRT_ENV
CODEGEN_FLAGS = ("-O1", "-fPIC", "-shared")
_CACHE: dict[tuple[str, Path | None], CompiledKernels] = {}


def kernels_for(hill: Hill, candidates: int,
                codegen: str | Path | None = None) -> tuple[CompiledKernels, float]:
    """The compiled kernels of this hill, built once per process and kept (keyed by the
    hill's spec and the C cache directory ``codegen``, default $CONVNAV_RRT_CODEGEN, else
    interpreted), with the functions for ``candidates`` candidates and every steering size
    already built; and the seconds spent building in this call (0 when cached). Building
    happens here, outside any search's timed region."""
    t = time.perf_counter()
    key = (json.dumps(hill.spec(), sort_keys=True), cache_dir(codegen, ENV))
    kern = _CACHE.get(key)
    if kern is None:
        kern = _CACHE[key] = CompiledKernels(hill, codegen=key[1])
    kern.warm(candidates)
    return kern, time.perf_counter() - t


class CompiledKernels:
    """The RRT kernels for one hill (built on first use, then reused); ``codegen``: a
    directory for them compiled to C (None: interpreted by CasADi)."""

    def __init__(self, hill: Hill, codegen: str | Path | None = None) -> None:
        self.codegen = None if codegen is None else Path(codegen).expanduser()
        # the functions' C names carry the hill, so that no two libraries share a symbol
        self._tag = hashlib.sha256(json.dumps(hill.spec(), sort_keys=True).encode()
                                   ).hexdigest()[:12]
        fun = HillFunctions(hill)
        self._fun = fun
        # ca.cse on the whole kernels where the hill is closed-form (it finds ~7% more to
        # share on the paper hill, in under a second); not where h calls a function with
        # data (a grid's B-spline), whose cost there grows with the data (see _Shared)
        gh = fun.grad_hess
        self._cse = all(gh.instruction_id(i) != ca.OP_CALL for i in range(gh.n_instructions()))
        q = ca.SX.sym("q", 2)
        th, p, a = ca.SX.sym("theta"), ca.SX.sym("p"), ca.SX.sym("a")
        g0, h0 = ca.SX.sym("g0", 2), ca.SX.sym("h0", 2, 2)
        self._one = ca.Function("cand", [q, th, p, a, g0, h0],
                                list(_action(fun, q, th, p, a, known=(g0, h0))))
        pw = ca.SX.sym("powers", len(STAR_BRANCH_POWERS))
        self._one_powers = ca.Function("branch", [q, th, pw, a], list(_action(fun, q, th, pw, a)))
        self._maps: dict[int, _Buffered] = {}
        # Steering: Newton on (theta, length) so that the flow from q ends at the target.
        tgt = ca.SX.sym("t", 2)
        x = ca.SX.sym("x", 2)  # (theta, length)
        res = arc_flow(fun, q, x[0], 1.0, x[1], SUBSTEPS)[0] - tgt
        jac = ca.jacobian(res, x)
        newton = ca.Function("newton", [q, tgt, x], [x - ca.solve(jac, res), res])
        g = fun.grad(q)
        z = ca.vertcat(ca.atan2(tgt[1] - q[1], tgt[0] - q[0]) - ca.atan2(g[1], g[0]),
                       ca.norm_2(tgt - q))
        for _ in range(NEWTON_STEPS):
            z = newton(q, tgt, z)[0]
        final = arc_flow(fun, q, z[0], 1.0, z[1], SUBSTEPS)[0] - tgt
        self._steer_one = ca.Function("steer", [q, tgt], [z[0], z[1], ca.norm_2(final)])
        self._steer_maps: dict[int, _Buffered] = {}
        self._branch_maps: dict[int, _Buffered] = {}

    def _buffered(self, name: str, args: list[ca.SX], out: ca.SX) -> _Buffered:
        """The function ``name`` of ``args`` -> ``out``, compiled to C when a cache is set
        (interpreted, after one warning for the whole set, when it cannot be)."""
        f = ca.Function(f"rrt_{name}_{self._tag}", args, [out])
        if self.codegen is not None:
            library = compiled_library(lambda c: f.generate(c, {"with_header": False}),
                                       f"{f.name()}.c", "rrt", self.codegen, CODEGEN_FLAGS,
                                       "RRT kernel")
            if library is None:
                self.codegen = None  # warned once; the rest stay interpreted too
            else:
                f = ca.external(f.name(), str(library))
        return _Buffered(f)

    def warm(self, candidates: int) -> None:
        """Build the functions a search with ``candidates`` candidates calls (candidates,
        branches and steering at every size), so that none is built inside a search."""
        if candidates not in self._maps:
            self._maps[candidates] = self._flat(candidates)
        for size in STEER_SIZES:
            self.steer(np.zeros((size, 2)) + 0.5, np.array([0.6, 0.6]))
            self.branches(np.zeros((size, 2)) + 0.5, np.zeros(size), np.full(size, 0.01),
                          np.array(STAR_BRANCH_POWERS))

    def candidates(
        self, q: NDArray[np.float64], theta: NDArray[np.float64], p: NDArray[np.float64],
        length: float, sample: NDArray[np.float64], bias: float,
        box: tuple[float, float, float, float], code: float, slope_floor: float = 0.0,
        slope_ceiling: float = np.inf, step_error: float = np.inf,
    ) -> tuple[NDArray[np.float64], ...]:
        """For candidates from one node q (2,): ends (C, 2), I (C,), D_a (C,), D_m (C,) and
        the selection score |end - sample| exp(bias D_a), +inf where the end leaves ``box``
        (x_min, x_max, y_min, y_max), the constraint of ``code`` (``kernel_code``) fails or
        |grad h| leaves [``slope_floor``, ``slope_ceiling``] on the way (flat or steep ground,
        ``convnav.flat``) or the RK4 steps' error estimate (``_arc_step``, the root of the
        sum of their squares) exceeds ``step_error`` times the length."""
        c = theta.size
        f = self._maps.get(c)
        if f is None:
            f = self._maps[c] = self._flat(c)
        buf = f.x  # written in place, then the function runs on it
        buf[0:2] = q
        buf[2:2 + c] = theta
        buf[2 + c:2 + 2 * c] = p
        buf[2 + 2 * c] = length
        buf[3 + 2 * c:5 + 2 * c] = sample
        buf[5 + 2 * c] = bias
        buf[6 + 2 * c:10 + 2 * c] = box
        buf[10 + 2 * c] = code
        buf[11 + 2 * c] = slope_floor * slope_floor
        buf[12 + 2 * c] = min(slope_ceiling, 1e150) ** 2
        buf[13 + 2 * c] = min(step_error, 1e150) ** 2
        out = f.run()
        return (out[: 2 * c].reshape(c, 2), out[2 * c:3 * c], out[3 * c:4 * c],
                out[4 * c:5 * c], out[5 * c:])

    def _flat(self, c: int) -> _Buffered:
        """All c candidates as one SX function of one flat input, common terms shared."""
        x = ca.SX.sym("x", 3 + 2 * c + 11)
        q, th, p, a = x[0:2], x[2:2 + c].T, x[2 + c:2 + 2 * c].T, x[2 + 2 * c]
        rest = x[3 + 2 * c:]
        sample, bias, box, mode = rest[0:2], rest[2], rest[3:7], rest[7]
        floor2, ceiling2, error2 = rest[8], rest[9], rest[10]
        g0, h0 = self._fun.grad_hess(q)  # once for all candidates (they share the start)
        end, integral, da, dm, dm_path, slope2, steep2, err2 = self._one.map(c)(q, th, p, a,
                                                                                 g0, h0)
        dist = ca.sqrt((end[0, :] - sample[0]) ** 2 + (end[1, :] - sample[1]) ** 2)
        score = dist * ca.exp(bias * da)
        inside = (end[0, :] >= box[0]) * (end[0, :] <= box[1]) * (end[1, :] >= box[2]) \
            * (end[1, :] <= box[3])
        allowed = ca.if_else(mode == KERNEL_CODES[Constraint.DM], dm < 0,
                             ca.if_else(mode == KERNEL_CODES[Constraint.DA], da < 0,
                                        ca.if_else(mode == PATH_DM_CODE, dm_path < 0, 1)))
        score = ca.if_else(inside * allowed * (slope2 >= floor2) * (steep2 <= ceiling2)
                           * (err2 <= error2 * a * a), score, np.inf)
        out = ca.vertcat(ca.vec(end), integral.T, da.T, dm.T, score.T)
        return self._buffered(f"cand{c}", [x], ca.cse(out) if self._cse else out)

    def branches(
        self, nodes: NDArray[np.float64], theta: NDArray[np.float64],
        length: NDArray[np.float64], powers: NDArray[np.float64],
    ) -> tuple[NDArray[np.float64], ...]:
        """For branches (B,) and each of the 3 powers: D_a, D_m at unit speed, the
        path-wise D_m, I = int |g|^(p-1) ds, and the smallest and largest |grad h|^2 on
        the way and the squared RK4 error estimate (``_arc_step``; these three the same at
        every power), each shape (B, 3)."""
        b = nodes.shape[0]
        size = next((n for n in STEER_SIZES if n >= b), None)
        if size is None:
            parts = [self.branches(nodes[i:i + STEER_SIZES[-1]], theta[i:i + STEER_SIZES[-1]],
                                   length[i:i + STEER_SIZES[-1]], powers)
                     for i in range(0, b, STEER_SIZES[-1])]
            return tuple(np.concatenate(col) for col in zip(*parts, strict=True))
        f = self._branch_maps.get(size)
        if f is None:
            x = ca.SX.sym("x", 4 * size + 3)
            qs = ca.reshape(x[: 2 * size], 2, size)
            th, ln, pw = x[2 * size:3 * size].T, x[3 * size:4 * size].T, x[4 * size:]
            _, integral, da, dm, dm_path, slope2, steep2, err2 = self._one_powers.map(size)(
                qs, th, pw, ln)
            outs = []
            for k in range(len(STAR_BRANCH_POWERS)):
                outs += [da[k, :].T, dm[k, :].T, dm_path[k, :].T, integral[k, :].T, slope2.T,
                         steep2.T, err2.T]
            out = ca.vertcat(*outs)
            f = self._branch_maps[size] = self._buffered(f"branch{size}", [x],
                                                         ca.cse(out) if self._cse else out)
        at = _padded(f.x, 0, nodes, size, nodes[0])  # the padding repeats the first node
        at = _padded(f.x, at, theta, size, 0.0)
        at = _padded(f.x, at, length, size, 1e-3)
        f.x[at:] = powers
        blocks = f.run().reshape(21, size)[:, :b]
        return tuple(blocks[j::7].T.copy() for j in range(7))

    def steer(self, nodes: NDArray[np.float64], target: NDArray[np.float64]) -> tuple[
            NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(theta, length, residual) of exact branches from nodes (B, 2) to targets (B, 2)
        or to one target (2,)."""
        b = nodes.shape[0]
        targets = np.broadcast_to(np.asarray(target, dtype=float), (b, 2))
        size = next((n for n in STEER_SIZES if n >= b), None)
        if size is None:
            top = STEER_SIZES[-1]
            parts = [self.steer(nodes[i:i + top], targets[i:i + top]) for i in range(0, b, top)]
            th_, ln_, res_ = zip(*parts, strict=True)
            return np.concatenate(th_), np.concatenate(ln_), np.concatenate(res_)
        f = self._steer_maps.get(size)
        if f is None:
            x = ca.SX.sym("x", 4 * size)
            th, ln, res = self._steer_one.map(size)(ca.reshape(x[: 2 * size], 2, size),
                                                    ca.reshape(x[2 * size:], 2, size))
            f = self._steer_maps[size] = self._buffered(f"steer{size}", [x],
                                                        ca.vertcat(th.T, ln.T, res.T))
        at = _padded(f.x, 0, nodes, size, nodes[0])  # the padding repeats the first branch
        _padded(f.x, at, targets, size, targets[0])
        out = f.run()
        return (np.angle(np.exp(1j * out[:b])), out[size:size + b],
                out[2 * size:2 * size + b])
