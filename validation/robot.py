"""What a robot knows: the local slope from its IMU and its heading, nothing else.

The accelerometer at rest measures the specific force, +g along the world's up axis, in
the chassis frame; its direction u_b gives roll and pitch (ZYX Euler: pitch = asin(-u_x),
roll = atan2(u_y, u_z)). The heading sensor gives the yaw. Together they give the chassis
up-axis in the world frame, n = R(yaw, pitch, roll) e_z, which for a robot resting on the
ground is the surface normal; the surface slope is then dz/dx = -n_x / n_z,
dz/dy = -n_y / n_z, and in plan units grad h = (L / S) (dz/dx, dz/dy).

The robot never uses its position.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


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
