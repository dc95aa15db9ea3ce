"""`make demo` runs end to end: plans, kinematic and physics figures, recordings."""

from __future__ import annotations

from pathlib import Path

from convnav.planfile import read_plan
from validation.demo import main
from validation.swarm import FAST_TIMESTEP_S


def test_demo_runs_and_writes_readable_plans(tmp_path: Path, capsys) -> None:
    # 4 robots at 0.6 m/s and a 5 ms step instead of make demo's 40 at 0.15 m/s and
    # 1.25 ms, for the suite's time budget; the same code path.
    assert main(str(tmp_path), robots=4, speed_mps=0.6, timestep=FAST_TIMESTEP_S) == 0
    out = capsys.readouterr().out
    assert "T-OPT m2" in out and "B-RRT m3" in out and "no feasible plan" not in out
    names = sorted(p.name for p in tmp_path.glob("demo_*.json"))
    assert names == ["demo_m2.json", "demo_m3.json", "demo_m8.json", "demo_straight.json"]
    for p in tmp_path.glob("demo_*.json"):
        assert len(read_plan(p).segments) >= 1
    # The physics table, and the recordings (each well under the 50 MB target).
    assert "physics (MuJoCo, 5 robots) against kinematic" in out
    assert "verdict" in out
    for name in ("demo.rrd", "demo_straight.rrd"):
        rrd = tmp_path / name
        assert rrd.exists() and 0 < rrd.stat().st_size < 50e6
    assert "rerun " in out and "demo.rrd" in out
    png = tmp_path / "demo.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
