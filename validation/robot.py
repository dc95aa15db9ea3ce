"""What a robot knows: the local slope from its IMU and its heading, nothing else.

The accelerometer at rest measures the specific force, +g along the world's up axis, in
the chassis frame; its direction u_b gives roll and pitch (ZYX Euler: pitch = asin(-u_x),
roll = atan2(u_y, u_z)). The heading sensor gives the yaw. Together they give the chassis
up-axis in the world frame, n = R(yaw, pitch, roll) e_z, which for a robot resting on the
ground is the surface normal; the surface slope is then dz/dx = -n_x / n_z,
dz/dy = -n_y / n_z, and in plan units grad h = (L / S) (dz/dx, dz/dy).

The onboard controller (:class:`OnboardController`) reads the chassis up-axis from the
orientation sensor's attitude by default (what an AHRS reports as roll and pitch; the
accelerometer's tilt is the alternative, exact at rest but, while driving, contaminated by
the robot's own accelerations: measured 0.17 plan units of end-point error against 0.02
on a 1.2-unit straight line). It low-passes the up-axis with a 0.3 s time constant, which
averages the heightfield's flat triangles (5 cm cells) over ~4.5 cm of travel at
0.15 m/s: on the fixed test plans it cut |d log E_a| from 0.030 to 0.006 (jagged RRT) and
from 1.62 to 1.39 (T-OPT m8) against 0.1 s.

The robot never uses its position.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from convnav.errors import InvalidParameterError, check_number


def wrap_angle(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """Angles wrapped to [-pi, pi)."""
    return np.asarray(np.remainder(a + np.pi, 2.0 * np.pi) - np.pi)


def yaw_from_quat(quat: ArrayLike) -> NDArray[np.float64]:
    """ZYX yaw of unit quaternions (..., 4) in MuJoCo's (w, x, y, z) order."""
    q = np.asarray(quat, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.asarray(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def normal_from_imu(accel: ArrayLike, yaw: ArrayLike) -> NDArray[np.float64]:
    """World-frame chassis up-axis (..., 3) from the body-frame accelerometer (..., 3) and
    the yaw (...)."""
    a = np.asarray(accel, dtype=float)
    u = a / np.linalg.norm(a, axis=-1, keepdims=True)
    pitch = np.arcsin(np.clip(-u[..., 0], -1.0, 1.0))
    roll = np.arctan2(u[..., 1], u[..., 2])
    psi = np.asarray(yaw, dtype=float)
    cy, sy = np.cos(psi), np.sin(psi)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cr, sr = np.cos(roll), np.sin(roll)
    # R e_z for R = Rz(psi) Ry(pitch) Rx(roll).
    return np.stack([cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr], axis=-1)


def gradient_estimate(accel: ArrayLike, yaw: ArrayLike, horizontal_m: float,
                      vertical_m: float) -> NDArray[np.float64]:
    """Estimated grad h in plan units (..., 2) from the IMU and the heading."""
    n = normal_from_imu(accel, yaw)
    slope = np.stack([-n[..., 0] / n[..., 2], -n[..., 1] / n[..., 2]], axis=-1)
    return slope * (horizontal_m / vertical_m)


def up_from_quat(quat: ArrayLike) -> NDArray[np.float64]:
    """World-frame chassis up-axis R e_z (..., 3) of unit quaternions (w, x, y, z)."""
    q = np.asarray(quat, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)],
                    axis=-1)


def gradient_from_up(up: ArrayLike, horizontal_m: float,
                     vertical_m: float) -> NDArray[np.float64]:
    """grad h in plan units (..., 2) from the world-frame surface normal (..., 3)."""
    n = np.asarray(up, dtype=float)
    return np.stack([-n[..., 0] / n[..., 2], -n[..., 1] / n[..., 2]], axis=-1) \
        * (horizontal_m / vertical_m)


class Filter(StrEnum):
    """How the chassis up-axis is low-passed: one first-order stage (its estimate lags the
    tilt by ``filter_tau_s``), or a lag-free pair (double exponential smoothing,
    2 y1 - y2 with y2 the first stage's output filtered again: a tilt that changes at a
    steady rate is tracked without lag, at twice the first stage's high-frequency gain)."""

    FIRST_ORDER = "first-order"
    LAG_FREE = "lag-free"


class Tilt(StrEnum):
    """Which sensor gives the chassis tilt: the orientation (attitude) or the accelerometer."""

    ATTITUDE = "attitude"
    ACCELEROMETER = "accelerometer"


@dataclass(frozen=True)
class ControllerGains:
    """The onboard controller's settings.

    ``tilt``: "attitude" reads the chassis up-axis from the orientation sensor (an AHRS's
    roll and pitch), "accelerometer" from the low-passed specific force (exact at rest,
    contaminated by the robot's own accelerations while driving). ``filter_tau_s``: the
    up-axis low-pass time constant, and ``filter`` its kind (``Filter``; None: chosen for
    the hill by ``SwarmOptions.for_hill``, first-order where not chosen). Heading: PI on
    the wrapped heading error, turn rate limited to ``max_turn_rate``; speed limited to
    ``max_speed_mps`` separately (a per-wheel limit would starve steering while the speed
    ramps). ``catch_up_gain`` [1/s] feeds back the horizontal distance the wheels say the
    robot is behind its plan clock.
    """

    tilt: Tilt = Tilt.ATTITUDE
    filter_tau_s: float = 0.3
    filter: Filter | None = None
    heading_kp: float = 8.0
    heading_ki: float = 4.0
    max_turn_rate: float = 4.0
    max_speed_mps: float = 0.8
    catch_up_gain: float = 5.0
    turn_feedforward: bool = True
    heading_lead_s: float = 0.125
    half_track_m: float = 0.07
    wheel_radius_m: float = 0.04

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "tilt", Tilt(self.tilt))
        except ValueError:
            raise InvalidParameterError(
                f"tilt must be 'attitude' or 'accelerometer', got {self.tilt!r}") from None
        if self.filter is not None:
            try:
                object.__setattr__(self, "filter", Filter(self.filter))
            except ValueError:
                raise InvalidParameterError(
                    f"filter must be 'first-order' or 'lag-free', got {self.filter!r}") from None
        for name in ("filter_tau_s", "max_turn_rate", "max_speed_mps", "half_track_m",
                     "wheel_radius_m"):
            check_number(name, getattr(self, name), low=0.0, strict=True)
        for name in ("heading_kp", "heading_ki", "catch_up_gain", "heading_lead_s"):
            check_number(name, getattr(self, name), low=0.0)


class OnboardController:
    """The power controller run on the robots' own sensors, for many robots at once.

    Per control step and robot: filter the chassis up-axis, estimate grad h from it
    (:func:`gradient_from_up`), steer to angle(grad h) + theta_k, and drive at the plan's
    horizontal speed alpha_k |grad h|^(1 - p_k) L (``alpha_scaled`` already carries the time
    scale), converted to speed along the surface with the sensed slope along the heading.
    The distance covered is integrated from the wheel encoders, projected to the horizontal
    with the same slope, and the lag behind the plan clock is fed back. No position is read.
    A robot that senses a slope below ``flat_slope`` (``convnav.flat``) stops for good, wheels
    and turning, as a kinematic particle that reaches flat ground stays where it stopped;
    ``stopped`` (n,) says which. (Unlatched, a stopped robot whose sensed slope rose over the
    threshold again would drive on with the lag its plan clock ran up while it stood.)
    """

    def __init__(self, gains: ControllerGains, scale: Any, dt: float, quat: ArrayLike,
                 accel: ArrayLike, wheel_angle: ArrayLike, flat_slope: float = 0.0) -> None:
        self.g, self.scale, self.dt = gains, scale, dt
        self.flat_slope = flat_slope  # |grad h| below which a robot stops (convnav.flat)
        self.beta = dt / (gains.filter_tau_s + dt)
        self.up = self._up(quat, accel)
        self.lag_free = gains.filter is Filter.LAG_FREE
        self.up2 = self.up.copy()  # the second stage of the lag-free filter
        self.estimate = self.up.copy()  # the filtered up-axis the slope is read from
        self.angle = np.array(wheel_angle, dtype=float)
        n = self.angle.shape[0]
        self.planned = np.zeros(n)
        self.stopped = np.zeros(n, dtype=bool)
        self.travelled = np.zeros(n)
        self.integral = np.zeros(n)
        self.last_dir: NDArray[np.float64] | None = None

    def _up(self, quat: ArrayLike, accel: ArrayLike) -> NDArray[np.float64]:
        if self.g.tilt is Tilt.ATTITUDE:
            return up_from_quat(quat)
        return normal_from_imu(accel, yaw_from_quat(quat))

    def command(self, quat: ArrayLike, accel: ArrayLike, wheel_angle: ArrayLike,
                theta: float, p: float, alpha_scaled: float,
                gradient: ArrayLike | None = None
                ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Wheel speed commands (left, right) [rad/s] for one control step.

        ``gradient`` (n, 2), plan units, replaces the tilt estimate. It exists only for the
        diagnostic ``SwarmOptions(sensing="exact")``, which hands the robots the analytic
        gradient at their true positions to separate slope-sensing error from locomotion
        error; a real robot has no such input."""
        g = self.g
        self.up += self.beta * (self._up(quat, accel) - self.up)
        if self.lag_free:
            self.up2 += self.beta * (self.up - self.up2)
            self.estimate = 2.0 * self.up - self.up2
        else:
            self.estimate = self.up
        L, S = self.scale.horizontal_m, self.scale.vertical_m
        if gradient is None:
            # gradient_from_up, written out: the ratio n_xy / n_z needs no normalization.
            up = self.estimate
            k = -(L / S) / up[:, 2]
            gx, gy = up[:, 0] * k, up[:, 1] * k
        else:
            grad = np.asarray(gradient, dtype=float)
            gx, gy = grad[:, 0], grad[:, 1]
        yaw = yaw_from_quat(quat)
        direction = np.arctan2(gy, gx)
        heading = direction + theta
        ff: NDArray[np.float64] | float = 0.0
        if g.turn_feedforward and self.last_dir is not None:
            ff = wrap_angle(direction - self.last_dir) / self.dt
        self.last_dir = direction
        v_h = alpha_scaled * np.hypot(gx, gy) ** (1.0 - p) * L  # horizontal m/s
        slope = (S / L) * (gx * np.cos(yaw) + gy * np.sin(yaw))
        stretch = np.sqrt(1.0 + slope * slope)  # surface metres per horizontal metre
        angle = np.array(wheel_angle, dtype=float)
        self.travelled += (angle - self.angle) * g.wheel_radius_m / stretch
        self.angle = angle
        lag = self.planned - self.travelled
        v = np.minimum(np.maximum(v_h * stretch + g.catch_up_gain * lag, 0.0), g.max_speed_mps)
        if self.flat_slope > 0.0:  # on ground too flat to steer by, a robot stops
            self.stopped |= np.hypot(gx, gy) < self.flat_slope
            v = np.where(self.stopped, 0.0, v)
        err = wrap_angle(heading - yaw)
        bound = g.max_turn_rate / max(g.heading_ki, 1e-9)
        self.integral = np.minimum(np.maximum(self.integral + err * self.dt, -bound), bound)
        w = np.minimum(np.maximum(ff + g.heading_kp * err + g.heading_ki * self.integral,
                                  -g.max_turn_rate), g.max_turn_rate)
        if self.flat_slope > 0.0:
            w = np.where(self.stopped, 0.0, w)
        self.planned += v_h * self.dt
        r, b = g.wheel_radius_m, g.half_track_m
        return (v - w * b) / r, (v + w * b) / r
