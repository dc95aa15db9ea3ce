"""validation.calibrate: the floor is the stated quantile of the saturated plans' physics
log E_a, with the planner, the kinematic simulator and the rollouts replaced by fixed
numbers (the real calibration takes tens of minutes; its result is in calibration.json)."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

import validation.calibrate as cal
from validation.calibrate import CalibrationOptions, calibrate
from validation.swarm import SwarmOptions
from validation.verdict import CalibrationError

# Per pair and method (m2, m8, m9): kinematic log E_a and the physics log E_a.
KIN = [(-9.0, -3.0, -8.5), (-8.2, -8.1, -2.0), (-1.0, -9.5, -8.0), (-10.0, -8.4, -8.05)]
PHYS = [(-7.1, -3.0, -7.3), (-8.15, -7.0, -2.0), (-1.0, -7.2, -7.95), (-6.9, -8.3, -7.6)]


@pytest.fixture
def fake(monkeypatch: pytest.MonkeyPatch) -> list[tuple[int, int]]:
    """Plans are (pair, method) tuples; returns the list of the rollouts made."""
    methods = list(cal.CALIBRATION_METHODS)
    made: list[tuple[int, int]] = []
    pair = iter(range(len(KIN)))
    state: dict[str, int] = {}

    class Solver:
        def __init__(self, hill: Any) -> None:
            pass

        def solve(self, start: Any, goal: Any, preset: Any, method: str) -> Any:
            j = methods.index(method)
            if j == 0:
                state["pair"] = next(pair)
            return SimpleNamespace(feasible=True, plan=(state["pair"], j))

    def simulate(plan: tuple[int, int], hill: Any, particles: int) -> Any:
        return SimpleNamespace(log_E_a=KIN[plan[0]][plan[1]])

    def compare(plan: tuple[int, int], hill: Any, options: SwarmOptions, terrain: Any,
                resolution: Any) -> Any:
        made.append(plan)
        i, j = plan
        # the rerun (settle changed) lands 0.1 higher
        phys = PHYS[i][j] + (0.1 if options.settle_s != SwarmOptions().settle_s else 0.0)
        return SimpleNamespace(kinematic=SimpleNamespace(log_E_a=KIN[i][j]),
                               physics=SimpleNamespace(log_E_a=phys, invalid=[]),
                               delta_log_E_m=0.01)

    monkeypatch.setattr(cal, "Topt", Solver)
    monkeypatch.setattr(cal, "simulate", simulate)
    monkeypatch.setattr(cal, "compare", compare)
    monkeypatch.setattr(cal, "build_terrain", lambda hill, scale: None)
    return made


def test_the_floor_is_the_quantile_of_the_saturated_plans(fake: list[tuple[int, int]]) -> None:
    how = CalibrationOptions(pairs=len(KIN), threshold=-8.0, max_plans=6, min_plans=3,
                             target_half_width=1e-9)  # never narrow enough: all 6
    entry = calibrate(SwarmOptions(particles=5), how)
    saturated = [(i, j) for i in range(len(KIN)) for j in range(3) if KIN[i][j] <= -8.0][:6]
    assert sorted(set(fake)) == saturated and len(fake) == 12  # two rollouts each
    phys = np.array([PHYS[i][j] for i, j in saturated])
    assert entry["log_E_a"] == round(float(np.quantile(phys, 0.9)), 4)
    stats = entry["statistics"]
    assert stats["plans"] == 6 and stats["run_to_run_median"] == pytest.approx(0.1)
    # physics follows (-8.2, -8.15) and (-8.0, -7.95): 2 of 6, not most
    assert stats["following_kinematic"] == 2
    assert "2 of 6 within 0.15" in entry["source"] and "upper bound" not in entry["source"]
    assert entry["configuration"]["robots"] == 5


def test_a_floor_the_plans_do_not_reach_is_called_an_upper_bound(
        fake: list[tuple[int, int]], monkeypatch: pytest.MonkeyPatch) -> None:
    # physics follows every plan: none saturates, so the quantile only bounds the floor
    monkeypatch.setattr(f"{__name__}.PHYS", [tuple(k + 0.05 for k in row) for row in KIN])
    entry = calibrate(SwarmOptions(particles=5),
                      CalibrationOptions(pairs=len(KIN), max_plans=4, min_plans=2,
                                         target_half_width=1e-9))
    assert entry["statistics"]["following_kinematic"] == 4
    assert "4 of 4 within 0.15" in entry["source"] and "upper bound" in entry["source"]


def test_too_few_saturated_plans_is_an_error(fake: list[tuple[int, int]]) -> None:
    with pytest.raises(CalibrationError, match="only 2 saturated plans"):
        calibrate(SwarmOptions(particles=5),
                  CalibrationOptions(pairs=1, threshold=-8.0, min_plans=3, max_plans=5))


def test_plans_are_added_until_the_floor_interval_is_narrow_enough(
        fake: list[tuple[int, int]], monkeypatch: pytest.MonkeyPatch) -> None:
    # every saturated plan lands at the same physics figure: the interval is a point, so
    # the calibration stops at min_plans; the stored interval is [floor, floor]
    monkeypatch.setattr(f"{__name__}.PHYS", [(-7.5, -7.5, -7.5)] * len(KIN))
    entry = calibrate(SwarmOptions(particles=5),
                      CalibrationOptions(pairs=len(KIN), min_plans=3, max_plans=6))
    assert entry["statistics"]["plans"] == 3 and entry["interval"] == [-7.5, -7.5]
    assert "half-width 0.00" in entry["source"]


def test_the_floor_interval_is_a_bootstrap_over_plans() -> None:
    from validation.verdict import floor_interval

    rng = np.random.default_rng(1)
    few = rng.normal(-7.8, 0.4, 10)
    many = rng.normal(-7.8, 0.4, 80)
    f10, lo10, hi10 = floor_interval(few, 0.9)
    f80, lo80, hi80 = floor_interval(many, 0.9)
    assert f10 == pytest.approx(np.quantile(few, 0.9)) and lo10 <= f10 <= hi10
    assert lo80 <= f80 <= hi80 and (hi80 - lo80) < 0.8 * (hi10 - lo10)  # narrower with n
    assert floor_interval(few, 0.9) == (f10, lo10, hi10)  # seeded: reproducible
    # the interval covers the population quantile -7.8 + 1.2816 * 0.4 in most draws
    truth = -7.8 + 1.2816 * 0.4
    hits = sum(lo <= truth <= hi for lo, hi in (
        floor_interval(rng.normal(-7.8, 0.4, 40), 0.9, resamples=500)[1:] for _ in range(60)))
    assert hits >= 45


def test_a_stopped_calibration_resumes_from_its_journal(
        fake: list[tuple[int, int]], tmp_path: Any) -> None:
    how = CalibrationOptions(pairs=len(KIN), threshold=-8.0, max_plans=6, min_plans=3,
                             target_half_width=1e-9, rerun_plans=2)
    path = tmp_path / "journal.jsonl"
    entry = calibrate(SwarmOptions(particles=5), how, journal=path)
    assert len(fake) == 6 + 2  # the first 2 plans rolled out twice, the other 4 once
    assert entry["statistics"]["run_to_run_median"] == pytest.approx(0.1)
    lines = path.read_text().splitlines()
    assert len(lines) == 1 + 9  # the header, then every (pair, method) up to the 6th plan
    # stopped mid-write: the last attempt is cut off, and only it is redone
    path.write_text("\n".join(lines[:-1]) + "\n" + lines[-1][:7])
    fake.clear()
    again = calibrate(SwarmOptions(particles=5), how, journal=path)
    assert len(fake) == 1 and again["log_E_a"] == entry["log_E_a"]
    assert again["plans"] == entry["plans"]
    assert len(path.read_text().splitlines()) == 10


def test_a_journal_of_another_calibration_is_refused(
        fake: list[tuple[int, int]], tmp_path: Any) -> None:
    path = tmp_path / "journal.jsonl"
    how = CalibrationOptions(pairs=len(KIN), min_plans=2, max_plans=3)
    calibrate(SwarmOptions(particles=5), how, journal=path)
    with pytest.raises(CalibrationError, match="belongs to another calibration"):
        calibrate(SwarmOptions(particles=6), how, journal=path)  # another robot count
    with pytest.raises(CalibrationError, match="belongs to another calibration"):
        calibrate(SwarmOptions(particles=5), CalibrationOptions(
            pairs=len(KIN), min_plans=2, max_plans=3, threshold=-7.0), journal=path)
    path.write_text(path.read_text().splitlines()[0] + "\n{not json\n[]\n")
    with pytest.raises(CalibrationError, match="line 2 is not a calibration attempt"):
        calibrate(SwarmOptions(particles=5), how, journal=path)


def test_more_calibration_pairs_extend_the_same_list() -> None:
    from convnav.hill import PaperHill

    short = np.array(list(cal.calibration_pairs(PaperHill(), 130, 11)))
    long = np.array(list(cal.calibration_pairs(PaperHill(), 250, 11)))
    assert short.shape == (130, 2, 2) and long.shape == (250, 2, 2)
    assert np.array_equal(short, long[:130])
    assert not np.array_equal(long[:100], long[100:200])  # blocks are drawn apart
