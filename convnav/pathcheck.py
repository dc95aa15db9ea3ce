"""D_m along an executed path: the largest maximal divergence between integrator steps.

``segment_max_dm`` samples one segment's nominal path at every accepted step of the
simulator's integrator and at ``PATH_SAMPLES_PER_STEP - 1`` interior points of each step,
placed on the cubic Hermite interpolant of the step's end points and the controller's
velocity there (fourth-order accurate, like the integrator's own dense output).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from convnav.controller import power_field
from convnav.divergence import divergence_heading
from convnav.hill import Hill

FloatArray = NDArray[np.float64]
PATH_SAMPLES_PER_STEP = 4  # D_m samples per accepted integrator step (its start included)


def segment_max_dm(hill: Hill, t: FloatArray, q: FloatArray, theta: float, p: float,
                    alpha: float) -> float:
    """The largest D_m of one segment's nominal, at its accepted steps t (T,), q (T, 2)
    and PATH_SAMPLES_PER_STEP - 1 interior points of each step, placed on the cubic
    Hermite interpolant of the step's end points and the controller's velocity there
    (fourth-order accurate, like the integrator's own dense output)."""
    f = power_field(hill, q, theta, p, alpha)
    h = np.diff(t)[:, None]
    s = np.arange(1, PATH_SAMPLES_PER_STEP) / PATH_SAMPLES_PER_STEP
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    mid = (h00[None, :, None] * q[:-1, None] + h10[None, :, None] * (h * f[:-1])[:, None]
           + h01[None, :, None] * q[1:, None] + h11[None, :, None] * (h * f[1:])[:, None])
    pts = np.concatenate([q, mid.reshape(-1, 2)])
    return float(np.max(divergence_heading(hill, pts, theta, p, alpha).maximum))
