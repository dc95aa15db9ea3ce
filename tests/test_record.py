"""validation.record: recordings read back with rerun's RrdReader hold what the simulators
reported, pass ``rerun rrd verify``, and nothing else needs rerun."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from convnav.planfile import read_plan
from tests.problems import fast_swarm
from validation.compare import compare
from validation.record import record_comparison

DATA = Path(__file__).resolve().parent / "data"
ENTITIES = {
    "/world/terrain", "/world/gradient", "/world/goal", "/world/plan",
    "/world/kinematic/nominal", "/world/kinematic/particles", "/world/kinematic/hull",
    "/world/physics/nominal", "/world/physics/particles", "/world/physics/hull",
    "/world/physics/robots", "/plots/log_area_ratio/kinematic",
    "/plots/log_area_ratio/physics", "/plots/log_max_distance/kinematic",
    "/plots/log_max_distance/physics", "/plots/D_a", "/plots/D_m", "/plots/p", "/notes",
}


def _last(chunks: list[Any], entity: str, column: str) -> Any:
    """The value of ``column`` at the largest sim_time logged for ``entity``."""
    best_t, best = -math.inf, None
    for c in chunks:
        if c.entity_path != entity:
            continue
        rb = c.to_record_batch()
        times = rb.column("sim_time").cast("int64").to_pylist()
        values = rb.column(column).to_pylist()
        for t, v in zip(times, values, strict=True):
            if t >= best_t:
                best_t, best = t, v
    return best


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, Path]:
    cmp = compare(read_plan(DATA / "straight_p2.json"), options=fast_swarm(particles=8))
    path = tmp_path_factory.mktemp("rec") / "cmp.rrd"
    record_comparison(cmp, cmp.plan.build_hill(), path)
    return cmp, path


def test_the_recording_holds_what_the_simulators_reported(recorded: tuple[Any, Path]) -> None:
    from rerun.chunk import RrdReader

    cmp, path = recorded
    reader = RrdReader(str(path))
    (store,) = reader.recordings()
    assert store.application_id == "convnav" and store.recording_id
    chunks = list(reader.stream().to_chunks())
    assert ENTITIES <= {c.entity_path for c in chunks}
    for side, res in (("kinematic", cmp.kinematic), ("physics", cmp.physics)):
        pts = np.array(_last(chunks, f"/world/{side}/particles", "Points3D:positions"))
        np.testing.assert_allclose(pts[:, :2], res.particle_ends, atol=2e-6)
        la = _last(chunks, f"/plots/log_area_ratio/{side}", "Scalars:scalars")
        lm = _last(chunks, f"/plots/log_max_distance/{side}", "Scalars:scalars")
        assert la[0] == pytest.approx(math.log(res.E_a), abs=1e-9)
        assert lm[0] == pytest.approx(math.log(res.E_m), abs=1e-9)
    robots = _last(chunks, "/world/physics/robots", "Boxes3D:centers")
    assert len(robots) == 9


def test_the_recording_passes_rerun_verify(recorded: tuple[Any, Path]) -> None:
    rerun_cli = Path(sys.executable).parent / "rerun"
    r = subprocess.run([str(rerun_cli), "rrd", "verify", str(recorded[1])],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]


def test_simulators_do_not_import_rerun() -> None:
    code = ("import sys; import convnav.simulate, validation.swarm, validation.compare; "
            "sys.exit(1 if 'rerun' in sys.modules else 0)")
    assert subprocess.run([sys.executable, "-c", code], timeout=120).returncode == 0


def test_everything_else_works_without_rerun(monkeypatch: pytest.MonkeyPatch,
                                             tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    from convnav.cli import main as convnav_main
    from validation.cli import main as validation_main

    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun now raises ImportError
    plan = str(DATA / "straight_p2.json")
    assert convnav_main(["simulate", plan, "--particles", "6", "--json"]) == 0
    assert validation_main(["record", plan, "--out", str(tmp_path / "k.rrd")]) == 2
    assert "rerun-sdk is not installed" in capsys.readouterr().err
    assert not (tmp_path / "k.rrd").exists()


def test_kinematic_recordings_from_validation_record(tmp_path: Path) -> None:
    from rerun.chunk import RrdReader

    from validation.cli import main as validation_main

    out = tmp_path / "logs" / "k.rrd"
    assert validation_main(["record", str(DATA / "jagged_rrt_m3.json"), "--out",
                            str(out)]) == 0
    names = {c.entity_path for c in RrdReader(str(out)).stream().to_chunks()}
    assert "/world/kinematic/particles" in names and "/world/physics/particles" not in names
    assert validation_main(["record", str(DATA / "jagged_rrt_m3.json"), "--out",
                            str(tmp_path / "k.txt")]) == 2
