"""Imperfect robots and maps (validation.imperfections, validation.noisy,
validation.robustness): each imperfection moves a short rollout the way it should, zero
levels reproduce the ideal robot exactly, seeds reproduce, bad values are one-line errors."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from convnav.errors import InvalidParameterError
from convnav.planfile import read_plan
from convnav.simulate import simulate
from tests.problems import FAST_FLAGS, fast_swarm
from tests.test_hostile import _refused
from validation.cli import main as vmain
from validation.imperfections import Corruption, Imperfections
from validation.noisy import noisy_kinematic
from validation.robustness import run_sweep, tolerance
from validation.swarm import default_time_scale, rollout

DATA = Path(__file__).parent / "data"
STRAIGHT = read_plan(DATA / "straight_p2.json")
HILL = STRAIGHT.build_hill()


def _run(imp: Imperfections, plan=STRAIGHT):
    return rollout(plan, HILL, fast_swarm(particles=3, target_speed_mps=0.6, imperfections=imp))


@pytest.fixture(scope="module")
def ideal():
    return _run(Imperfections())


def test_zero_levels_reproduce_the_ideal_robot_exactly(ideal) -> None:
    again = _run(Imperfections(seed=12345, map_corr_m=7.0))  # a seed alone changes nothing
    assert np.array_equal(again.paths, ideal.paths)
    assert again.E_a == ideal.E_a and again.E_m == ideal.E_m


def test_seeds_reproduce_and_differ() -> None:
    a = _run(Imperfections(tilt_noise_deg=2.0, seed=3))
    b = _run(Imperfections(tilt_noise_deg=2.0, seed=3))
    c = _run(Imperfections(tilt_noise_deg=2.0, seed=4))
    assert np.array_equal(a.paths, b.paths)
    assert not np.array_equal(a.paths, c.paths)


@pytest.mark.parametrize("imp,at_least", [
    (Imperfections(tilt_bias_deg=3.0), 0.02),       # a biased slope turns the path
    (Imperfections(wheel_spread_pct=5.0), 0.005),   # odometry and speed off: a shorter run
    (Imperfections(wheel_mismatch_pct=10.0), 0.002),  # unequal wheels curve it
    (Imperfections(map_relief_m=0.05), 0.02),       # other ground under the wheels
    (Imperfections(friction=0.3), 0.1),             # the robot slides
])
def test_each_imperfection_moves_the_nominal_end(ideal, imp: Imperfections,
                                                 at_least: float) -> None:
    r = _run(imp)
    assert float(np.linalg.norm(r.end - ideal.end)) > at_least, imp


def test_a_compass_offset_cancels(ideal) -> None:
    """The controller steers relative to the gradient it senses, which it turns into the
    world frame with the same heading: a constant heading offset moves nothing."""
    r = _run(Imperfections(heading_bias_deg=10.0))
    assert not np.array_equal(r.paths, ideal.paths)
    assert float(np.linalg.norm(r.end - ideal.end)) < 1e-3


def test_sensor_corruption_is_a_rotation() -> None:
    c = Corruption(Imperfections(tilt_bias_deg=5.0, heading_noise_deg=3.0, seed=1), 4, 0.01)
    q = np.tile([1.0, 0.0, 0.0, 0.0], (4, 1))
    acc = np.tile([0.0, 0.0, 9.81], (4, 1))
    sq, sa = c.sense(q, acc)
    assert np.allclose(np.linalg.norm(sq, axis=1), 1.0)
    assert np.allclose(np.linalg.norm(sa, axis=1), 9.81)
    tilt = np.degrees(np.arccos(sa[:, 2] / 9.81))
    assert np.all(tilt > 0) and np.all(tilt < 25)


def test_noisy_kinematic_at_zero_is_the_simulator_and_a_bias_cancels() -> None:
    k = default_time_scale(STRAIGHT, HILL, fast_swarm(particles=8, target_speed_mps=0.6))
    ref = simulate(STRAIGHT, HILL, particles=8).log_E_a
    zero = noisy_kinematic(STRAIGHT, HILL, Imperfections(), k, particles=8, realizations=2)
    assert np.allclose(zero.log_E_a, ref, atol=2e-3)
    biased = noisy_kinematic(STRAIGHT, HILL, Imperfections(heading_bias_deg=10.0), k,
                             particles=8, realizations=2)
    assert np.allclose(biased.log_E_a, ref, atol=2e-3)
    walked = noisy_kinematic(STRAIGHT, HILL, Imperfections(heading_walk_deg=20.0), k,
                             particles=8, realizations=4)
    assert walked.median_log_E_a > ref + 0.15  # a drifting gyro spreads the cloud


def test_noisy_kinematic_predicts_physics_under_a_drifting_gyro() -> None:
    """Three physics seeds against twelve kinematic realizations, medians within 0.15 (one
    cloud of 8 robots scatters by about 0.3 from seed to seed)."""
    plan = read_plan(DATA / "convergent_topt_m2.json")
    hill = plan.build_hill()
    phys = [rollout(plan, hill, fast_swarm(particles=8, target_speed_mps=0.6,
                                           imperfections=Imperfections(heading_walk_deg=20.0,
                                                                       seed=s)))
            for s in range(3)]
    kin = noisy_kinematic(plan, hill, Imperfections(heading_walk_deg=20.0),
                          phys[0].time_scale, particles=8, realizations=12)
    med = float(np.median([p.log_E_a for p in phys]))
    assert med > simulate(plan, hill, particles=8).log_E_a + 0.3
    assert abs(kin.median_log_E_a - med) <= 0.15, (kin.log_E_a, [p.log_E_a for p in phys])


def test_tolerance_interpolates_and_says_never() -> None:
    assert tolerance([0.0, 1.0, 2.0], [-5.0, -4.5, -3.5]) == pytest.approx(1.5)
    assert tolerance([0.0, 1.0], [-5.0, -4.8]) == math.inf
    assert tolerance([0.0, 1.0], [-5.0, math.inf]) == 1.0


def test_the_sweep_writes_its_tables_and_resumes(tmp_path: Path) -> None:
    out = tmp_path / "rob"
    base = fast_swarm(particles=3, target_speed_mps=0.6)
    src = [("straight", "plan", DATA / "straight_p2.json")]
    s = run_sweep(src, "tilt_bias_deg", [2.0], base, out)
    assert s["levels"] == [0.0, 2.0]
    m = s["methods"]["plan"]
    assert m["median_log_Ea"][1] > m["median_log_Ea"][0]
    for name in ("robustness.csv", "table.md", "summary.json", "figures/tilt_bias_deg.png"):
        assert (out / name).is_file()
    stamps = {p.name: p.stat().st_mtime_ns for p in (out / "rows").iterdir()}
    run_sweep(src, "tilt_bias_deg", [2.0], base, out)
    assert {p.name: p.stat().st_mtime_ns for p in (out / "rows").iterdir()} == stamps
    with pytest.raises(Exception, match="other settings"):
        run_sweep(src, "tilt_bias_deg", [3.0], base, out)


def test_a_second_axis_reuses_the_first_sweeps_ideal_rows(tmp_path: Path) -> None:
    """--ideal: the ideal robot is the same rollout on every axis, so a friction sweep takes
    the tilt-bias sweep's level-0 rows (the same figures, marked reused) and rolls out only
    its own level; a sweep of other options is refused as a source."""
    base = fast_swarm(particles=3, target_speed_mps=0.6)
    src = [("straight", "plan", DATA / "straight_p2.json")]
    first = tmp_path / "tilt"
    run_sweep(src, "tilt_bias_deg", [2.0], base, first)
    ran: list[str] = []
    out = tmp_path / "friction"
    run_sweep(src, "friction", [0.5], base, out, ideal_from=first,
              on_row=lambda u, row, fresh: ran.append(f"{u.key} {fresh}"))
    assert ran == ["straight@nan False", "straight@0.5 True"]
    ideal = json.loads((first / "rows" / "straight@0.json").read_text())
    reused = json.loads((out / "rows" / "straight@nan.json").read_text())
    assert reused["phys_log_Ea"] == ideal["phys_log_Ea"] and reused["axis"] == "friction"
    assert reused["reused_from"] == str(first)
    with pytest.raises(InvalidParameterError, match=r"--ideal: .* other options"):
        run_sweep(src, "tilt_noise_deg", [1.0], replace(base, particles=4),
                  tmp_path / "noise", ideal_from=first)


def test_bad_values_are_one_line_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                        ) -> None:
    plan = str(DATA / "straight_p2.json")
    _refused(["rollout", plan, "--tilt-noise", "-1", *FAST_FLAGS], capsys,
             "--tilt-noise must be", vmain)
    _refused(["rollout", plan, "--wheel-mismatch", "nan", *FAST_FLAGS], capsys,
             "--wheel-mismatch: must be finite", vmain)
    _refused(["compare", plan, "--friction", "0", *FAST_FLAGS], capsys,
             "--friction must be", vmain)
    cfg = tmp_path / "imp.json"
    cfg.write_text(json.dumps({"tilt_noise": 1.0}))
    _refused(["rollout", plan, "--imperfections", str(cfg), *FAST_FLAGS], capsys,
             "unknown imperfection 'tilt_noise'", vmain)
    _refused(["robustness", plan, "--axis", "gravity", "--levels", "1", "--out",
              str(tmp_path / "r")], capsys, "--axis: invalid choice", vmain)
    _refused(["robustness", plan, "--axis", "tilt_bias_deg", "--levels", "1,x", "--out",
              str(tmp_path / "r")], capsys, "--levels: not numbers", vmain)
    assert not (tmp_path / "r").exists()


def test_with_map_error_the_true_terrain_explains_physics() -> None:
    """The robots drive on the map plus relief; the kinematic model run on that true
    terrain predicts where they end far better than the model on the map."""
    from validation.imperfections import perturbed_terrain, true_hill
    from validation.terrain import build_terrain

    imp = Imperfections(map_relief_m=0.05, seed=2)
    o = fast_swarm(particles=3, target_speed_mps=0.6, imperfections=imp)
    phys = rollout(STRAIGHT, HILL, o)
    truth = true_hill(perturbed_terrain(build_terrain(HILL, o.for_hill(HILL).terrain), imp))
    on_truth = simulate(STRAIGHT, truth, particles=3)
    on_map = simulate(STRAIGHT, HILL, particles=3)
    off_truth = float(np.linalg.norm(phys.end - on_truth.end))
    off_map = float(np.linalg.norm(phys.end - on_map.end))
    assert off_map > 0.02 and off_truth < 0.5 * off_map, (off_truth, off_map)


@pytest.mark.parametrize("lag_free", [False, True])
@pytest.mark.parametrize("omega", [0.5, 5.0, 30.0])
def test_the_heading_loop_passes_a_sinusoid_as_its_transfer_function_says(
        omega: float, lag_free: bool) -> None:
    """The model's heading loop (validation.noisy.HeadingLoop) against the continuous-time
    transfer function from a heading sensor error e to the heading offset d, derived by hand
    from the controller: L = 1/(1 + tau s) (lag-free: 2 L1 - L1^2), D/E = (s L + (kp +
    ki/s)(L - 1)) / (s + kp + ki/s), a linearization: the error is 0.01 rad. The 10 ms step
    costs a few percent at 30 rad/s."""
    from validation.noisy import CONTROL_PERIOD_S, HeadingLoop
    from validation.robot import ControllerGains, Filter

    g = ControllerGains(filter=Filter.LAG_FREE if lag_free else Filter.FIRST_ORDER)
    dt = CONTROL_PERIOD_S
    loop = HeadingLoop(np.zeros(1), g, dt)
    amp = 0.01
    t = np.arange(1, int(60.0 / dt) + 1) * dt
    d = np.array([loop.step(np.array([amp * math.sin(omega * tk)]))[0] for tk in t]) / amp
    tail = t > 40.0  # 20 s of steady state
    amplitude = np.hypot(2 * np.mean(d[tail] * np.sin(omega * t[tail])),
                         2 * np.mean(d[tail] * np.cos(omega * t[tail])))
    s = 1j * omega
    first = 1.0 / (1.0 + g.filter_tau_s * s)
    lpf = 2.0 * first - first * first if lag_free else first
    pi = g.heading_kp + g.heading_ki / s
    expected = abs((s * lpf + pi * (lpf - 1.0)) / (s + pi))
    assert amplitude == pytest.approx(expected, rel=0.06)
    if omega >= 30.0:  # fast errors reach the heading much reduced, unlike LPF[e] - e
        assert amplitude < 0.4 * abs(lpf - 1.0)


@pytest.mark.parametrize("lag_free", [False, True])
def test_the_model_filters_the_sensed_slope_as_the_robot_does(lag_free: bool) -> None:
    """Under white heading noise the robot low-passes its up-axis, a vector: the sensed
    slope turns by arg LPF[exp(i e)] and shrinks by |LPF[exp(i e)]|, about exp(-sigma^2/2)
    (the mean of cos e). HeadingLoop's direction (e + u) and ``magnitude`` against the
    robot's own controller (validation.robot.OnboardController) fed the sensed orientations
    of validation.imperfections on a tilted chassis standing still."""
    from types import SimpleNamespace

    from validation.imperfections import _quat_mul, _rotation_quat
    from validation.noisy import CONTROL_PERIOD_S, HeadingLoop
    from validation.robot import ControllerGains, Filter, OnboardController, gradient_from_up

    g = ControllerGains(filter=Filter.LAG_FREE if lag_free else Filter.FIRST_ORDER)
    dt, n, sigma = CONTROL_PERIOD_S, 64, math.radians(10.0)
    scale = SimpleNamespace(horizontal_m=10.0, vertical_m=0.5)
    tilt = _rotation_quat(np.tile([0.05, -0.12, 0.0], (n, 1)))  # grad h along some direction
    true = gradient_from_up(_up(tilt), 10.0, 0.5)
    rng = np.random.default_rng(3)
    ctrl = OnboardController(g, scale, dt, tilt, np.zeros((n, 3)), np.zeros(n))
    loop = HeadingLoop(np.zeros(n), g, dt)
    for _ in range(400):
        e = rng.normal(0.0, sigma, n)
        sensed = _quat_mul(_rotation_quat(np.column_stack([np.zeros((n, 2)), e])), tilt)
        ctrl.command(sensed, np.zeros((n, 3)), np.zeros(n), 0.0, 2.0, 0.01)
        loop.step(e)
    est = gradient_from_up(ctrl.estimate, 10.0, 0.5)
    turned = np.arctan2(est[:, 1], est[:, 0]) - np.arctan2(true[:, 1], true[:, 0])
    shrunk = np.hypot(*est.T) / np.hypot(*true.T)
    np.testing.assert_allclose(turned, loop.e + loop.u, atol=1e-9)
    np.testing.assert_allclose(shrunk, loop.magnitude, rtol=1e-9)
    assert np.mean(loop.magnitude) == pytest.approx(math.exp(-0.5 * sigma**2), abs=0.004)
    assert np.mean(loop.magnitude) < 0.99  # a 1.5% slower (p = 0) or faster (p = 2) robot


def _up(quat):
    from validation.robot import up_from_quat

    return up_from_quat(quat)
