"""J_accel, the plan-level smoothness figure that every method is compared by.

J_accel (Table 1) is the paper's acceleration cost, eq. (19) with gamma = 1e5, computed
from a plan alone and identically for every planner:

1. run the nominal robot through the plan (the kinematic simulator's integrator) to get
   the executed segment start points b_0 .. b_{K-1};
2. take each segment's commanded velocity at its own start, v_k = f(b_k; theta_k, p_k,
   alpha_k), the instantaneous velocity of the power controller (6). This is T-OPT's
   waypoint velocity for T-OPT plans, and it does not depend on segment durations;
3. J_accel = gamma * mean_{k=0..K-2} |v_{k+1} - v_k|^2 (0 for a single segment).

(Path length, the other plan-level figure, is ``SimulationResult.path_length``: the
nominal's arc length, integrated exactly as one more state of the simulation.)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from convnav.controller import power_field
from convnav.hill import Hill
from convnav.plan import Plan

GAMMA_ACCEL = 1e5


def segment_velocities(plan: Plan, boundaries: NDArray[np.float64], hill: Hill) -> NDArray:
    """v_k = f(b_k; theta_k, p_k, alpha_k) for each segment, shape (K, 2), from the
    executed boundaries (K + 1, 2)."""
    s = plan.segments
    return power_field(hill, boundaries[:-1], s.theta, s.p, s.alpha)


def acceleration_cost(
    plan: Plan,
    boundaries: NDArray[np.float64],
    hill: Hill,
    gamma: float = GAMMA_ACCEL,
) -> float:
    """The paper's J_accel for a plan, given its executed segment boundaries (K + 1, 2)."""
    v = segment_velocities(plan, boundaries, hill)
    if v.shape[0] < 2:
        return 0.0
    return float(gamma * np.mean(np.sum(np.diff(v, axis=0) ** 2, axis=-1)))
