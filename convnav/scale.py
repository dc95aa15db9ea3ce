"""Maps of any size planned at the paper's scale.

The paper's parameters (T-OPT's cost weights, step bound and margins, the RRTs' action
size and rewire radius, the curvature-cell lattice, the goal square's half width eta =
0.05) are tuned on its 4 x 2.5 map. A hill whose map is another size, a DEM in metres above
all, is planned in *map units*: plan units divided by the hill's scale

    s = (the map's smaller side) / 2.5,

so that every map looks to the planners like the paper's (s = 1 on the paper's map, where
nothing changes). Under q = s q', h = s h' the slopes are unchanged (grad h' = grad h), the
Hessian scales as H' = s H and the controller's gain as alpha' = alpha / s, while headings,
powers and durations stay the same; so a plan made on the scaled hill is the same plan on
the real one with its positions and gains multiplied by s (``scale_plan``). Options that are
lengths (action size, rewire radius, step bound, goal tolerance) are therefore read in map
units; the goal half width and the uncertainty radius of a plan are in plan units.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from convnav.hill import Domain, Hill
from convnav.plan import DEFAULT_GOAL_HALF_WIDTH, Plan, Segments

FloatArray = NDArray[np.float64]
PAPER_SIDE = 2.5  # the paper map's smaller side, plan units


def plan_scale(hill: Hill) -> float:
    """s: the map's smaller side over the paper's 2.5 (plan units per map unit)."""
    d = hill.domain
    return min(d.x_max - d.x_min, d.y_max - d.y_min) / PAPER_SIDE


def default_goal_half_width(hill: Hill) -> float:
    """The goal square's default half width on this hill: the paper's eta = 0.05 map units,
    i.e. 2% of the map's smaller side (0.05 on the paper's map), in plan units."""
    s = plan_scale(hill)
    return DEFAULT_GOAL_HALF_WIDTH if abs(s - 1.0) < 1e-12 else DEFAULT_GOAL_HALF_WIDTH * s


class ScaledHill:
    """The hill ``inner`` in map units: h'(q') = h(s q') / s on the map divided by s."""

    def __init__(self, inner: Hill, factor: float) -> None:
        self.inner = inner
        self.factor = float(factor)
        d = inner.domain
        s = self.factor
        self._domain = Domain(d.x_min / s, d.x_max / s, d.y_min / s, d.y_max / s)
        self.min_slope = getattr(inner, "min_slope", None)
        self.max_slope = getattr(inner, "max_slope", None)
        self.has_flat_ground = getattr(inner, "has_flat_ground", True)
        if hasattr(inner, "reach_fraction"):
            self.reach_fraction = inner.reach_fraction

    @property
    def domain(self) -> Domain:
        """The map divided by s."""
        return self._domain

    def height(self, q: ArrayLike) -> FloatArray:
        """h(s q) / s."""
        return np.asarray(self.inner.height(np.asarray(q, dtype=float) * self.factor)
                          / self.factor)

    def gradient(self, q: ArrayLike) -> FloatArray:
        """grad h(s q): slopes are unchanged."""
        return self.inner.gradient(np.asarray(q, dtype=float) * self.factor)

    def hessian(self, q: ArrayLike) -> FloatArray:
        """s H(s q)."""
        return self.inner.hessian(np.asarray(q, dtype=float) * self.factor) * self.factor

    def third_derivatives(self, q: ArrayLike) -> FloatArray:
        """s^2 T(s q)."""
        return (self.inner.third_derivatives(np.asarray(q, dtype=float) * self.factor)
                * self.factor**2)

    def gradient_and_hessian(self, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(grad h', H') in one pass where the inner hill has one."""
        both = getattr(self.inner, "gradient_and_hessian", None)
        qs = np.asarray(q, dtype=float) * self.factor
        if both is None:
            return self.inner.gradient(qs), self.inner.hessian(qs) * self.factor
        g, h = both(qs)
        return g, h * self.factor

    def derivative_bounds(self, lo: ArrayLike, hi: ArrayLike
                          ) -> tuple[FloatArray, FloatArray]:
        """The inner hill's bounds on the boxes times s: ||H'|| <= s ||H||,
        ||T'|| <= s^2 ||T|| (inf where the inner hill has none)."""
        inner = getattr(self.inner, "derivative_bounds", None)
        lo_ = np.atleast_2d(np.asarray(lo, dtype=float))
        if inner is None:
            n = lo_.shape[0]
            return np.full(n, np.inf), np.full((n, 2), np.inf)
        h, t = inner(lo_ * self.factor, np.asarray(hi, dtype=float) * self.factor)
        return h * self.factor, t * self.factor**2

    def casadi_height(self, q: Any) -> Any:
        """h'(q) as a CasADi expression, from the inner hill's."""
        from convnav.symbolic import symbolic_height

        return symbolic_height(self.inner)(q * self.factor) / self.factor

    def spec(self) -> dict[str, Any]:
        """A key for caches (never written to a plan: plans carry the real hill)."""
        return {"kind": "map-units", "factor": self.factor, "hill": self.inner.spec()}


def working_hill(hill: Hill) -> tuple[Hill, float]:
    """The hill the planners work on, and s: the hill itself (s = 1) on a map of the
    paper's size, else its ScaledHill."""
    s = plan_scale(hill)
    if abs(s - 1.0) < 1e-12:
        return hill, 1.0
    return ScaledHill(hill, s), s


def scale_plan(plan: Plan, factor: float, hill_spec: dict[str, Any],
               meta: dict[str, Any] | None = None) -> Plan:
    """The same plan with positions and gains multiplied by ``factor`` (map units -> plan
    units for factor s), on the hill ``hill_spec``."""
    if factor == 1.0 and meta is None:
        return plan
    seg = plan.segments
    return Plan(hill=hill_spec, start=tuple(np.asarray(plan.start) * factor),
                goal=tuple(np.asarray(plan.goal) * factor),
                segments=Segments(theta=seg.theta, p=seg.p, alpha=seg.alpha * factor,
                                  duration=seg.duration),
                goal_half_width=plan.goal_half_width * factor,
                uncertainty_radius=plan.radius * factor,
                waypoints=None if plan.waypoints is None else plan.waypoints * factor,
                method=plan.method, meta=plan.meta if meta is None else meta,
                base_dir=plan.base_dir)
