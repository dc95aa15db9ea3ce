"""validation.robot and validation.scene: static robots on the heightfield read the slope
from their IMU and heading; robots off the terrain are refused."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from convnav.errors import InvalidParameterError
from tests.problems import PAPER
from validation.robot import gradient_estimate, normal_from_imu, yaw_from_quat
from validation.scene import build_scene, robot_name
from validation.terrain import build_terrain


def test_static_robots_read_the_gradient_direction() -> None:
    """60 robots at random points and headings settle for 3 s with their wheels held.
    Their slope estimate (accelerometer tilt + heading, nothing else) points along the
    analytic gradient where they came to rest. Measured over this set: RMS 0.19 deg, max
    0.59 deg, magnitude within 0.9% (the chassis rests on three contacts ~12 cm apart on a
    curved surface of flat triangles); with MuJoCo's default soft contacts RMS 0.62, max
    1.54 deg, 2.9%, and with solref 0.01 some robots chattered (max 11 deg). Tolerances
    RMS 1 deg, max 2 deg, magnitude 5%."""
    terrain = build_terrain(PAPER)
    rng = np.random.default_rng(0)
    n = 60
    q = PAPER.domain.sample(rng, n)
    yaw = rng.uniform(-np.pi, np.pi, n)
    model = build_scene(terrain, q, yaw)
    data = mujoco.MjData(model)
    for _ in range(600):
        mujoco.mj_step(model, data)
    names = [robot_name(i) for i in range(n)]
    acc = np.array([data.sensor(f"{r}_acc").data for r in names])
    quat = np.array([data.sensor(f"{r}_quat").data for r in names])
    rest = np.array([data.body(r).xpos[:2] for r in names])
    est = gradient_estimate(acc, yaw_from_quat(quat), terrain.scale.horizontal_m,
                            terrain.scale.vertical_m)
    true = PAPER.gradient(terrain.to_plan(rest))
    ang = np.degrees(np.abs(np.angle(np.exp(1j * (np.arctan2(est[:, 1], est[:, 0])
                                                   - np.arctan2(true[:, 1], true[:, 0]))))))
    assert np.sqrt(np.mean(ang**2)) < 1.0 and ang.max() < 2.0
    ratio = np.linalg.norm(est, axis=1) / np.linalg.norm(true, axis=1)
    assert np.all(np.abs(ratio - 1) < 0.05)
    # Upright: nobody tipped over.
    assert all(data.body(r).xmat[8] > 0.8 for r in names)


def test_imu_geometry_by_hand() -> None:
    # Level and heading 0.3: the up axis is world z.
    np.testing.assert_allclose(normal_from_imu([0, 0, 9.81], 0.3), [0, 0, 1], atol=1e-15)
    # Facing +x, nose pitched up by 10 deg: world up has a +x component in the body frame,
    # the chassis normal leans back (-x), and the surface rises towards +x: dz/dx > 0.
    a = np.radians(10.0)
    n = normal_from_imu([9.81 * np.sin(a), 0, 9.81 * np.cos(a)], 0.0)
    np.testing.assert_allclose(n, [-np.sin(a), 0, np.cos(a)], atol=1e-12)
    g = gradient_estimate([9.81 * np.sin(a), 0, 9.81 * np.cos(a)], 0.0, 10.0, 0.5)
    np.testing.assert_allclose(g, [np.tan(a) * 20.0, 0.0], atol=1e-12)
    # Yaw from a quaternion about z.
    psi = 1.1
    assert abs(yaw_from_quat([np.cos(psi / 2), 0, 0, np.sin(psi / 2)]) - psi) < 1e-12


def test_robot_off_the_terrain_is_refused() -> None:
    terrain = build_terrain(PAPER)
    with pytest.raises(InvalidParameterError, match=r"robot r001 start .* lies off the terrain"):
        build_scene(terrain, [[0.0, 1.0], [3.0, 1.0]], [0.0, 0.0])


def _tilted(a: float, phi: np.ndarray) -> np.ndarray:
    """Unit quaternions (n, 4) of a chassis tilted by ``a`` towards directions ``phi``:
    up-axis (sin a cos phi, sin a sin phi, cos a), yaw 0."""
    axis = np.stack([-np.sin(phi), np.cos(phi), np.zeros_like(phi)], axis=-1)
    return np.concatenate([np.full((phi.size, 1), np.cos(a / 2)), np.sin(a / 2) * axis],
                          axis=-1)


@pytest.mark.parametrize("kind", ["first-order", "lag-free"])
def test_the_tilt_filter_lags_a_turning_slope_unless_lag_free(kind: str) -> None:
    """The slope's direction turns at a steady 0.1 rad/s (a robot crossing a valley): the
    first-order filter reads it tau * rate behind (0.03 rad at tau 0.3 s), the lag-free
    filter on time; both pass a constant tilt through unchanged."""
    from validation.robot import ControllerGains, OnboardController, up_from_quat
    from validation.terrain import TerrainScale

    gains = ControllerGains(filter=kind)
    dt, rate, a = 0.01, 0.1, np.radians(3.0)
    phi0 = np.array([0.2, -1.0])  # two robots
    robot = OnboardController(gains, TerrainScale(1.0, 1.0), dt, _tilted(a, phi0),
                              np.zeros((2, 3)), np.zeros(2))
    assert np.allclose(robot.estimate, up_from_quat(_tilted(a, phi0)))
    for i in range(1, 801):  # 8 s, many time constants
        phi = phi0 + rate * i * dt
        robot.command(_tilted(a, phi), np.zeros((2, 3)), np.zeros(2), 0.0, 0.0, 0.0)
    read = np.arctan2(robot.estimate[:, 1], robot.estimate[:, 0])
    lag = phi - read
    if kind == "first-order":  # the discrete filter's delay: (tau + dt) * rate, roughly
        assert np.allclose(lag, rate * (gains.filter_tau_s + dt), rtol=0.05)
    else:
        assert np.all(np.abs(lag) < 0.02 * rate * gains.filter_tau_s)


def test_a_robot_that_senses_flat_ground_stays_stopped() -> None:
    """Two robots on a 3 deg slope; robot 1 then reads a 0.5 deg tilt (below a 1 deg flat
    threshold) for one control step and 3 deg again. It stops its wheels and its turning at
    once and for good, as a kinematic particle that reaches flat ground stays stopped;
    robot 0 drives on. Without the latch robot 1 would drive again, with the whole lag to
    catch up."""
    from validation.robot import ControllerGains, OnboardController
    from validation.terrain import TerrainScale

    gains = ControllerGains(filter_tau_s=1e-6)  # the tilt read as it is, no filter lag
    dt, phi = 0.01, np.array([np.pi, np.pi])  # uphill along +x, the robots facing it
    slope, flat = np.radians(3.0), np.radians(0.5)
    robot = OnboardController(gains, TerrainScale(1.0, 1.0), dt, _tilted(slope, phi),
                              np.zeros((2, 3)), np.zeros(2), flat_slope=np.tan(np.radians(1.0)))

    def step(a1: float) -> tuple[np.ndarray, np.ndarray]:
        quat = np.concatenate([_tilted(slope, phi[:1]), _tilted(a1, phi[1:])])
        return robot.command(quat, np.zeros((2, 3)), np.zeros(2), 0.0, 0.5, 0.05)

    left, right = step(slope)
    assert np.all(left > 0) and np.all(right > 0) and not robot.stopped.any()
    step(flat)
    assert robot.stopped.tolist() == [False, True]
    for _ in range(50):
        left, right = step(slope)
        assert left[0] > 0 and right[0] > 0
        assert left[1] == 0.0 and right[1] == 0.0
