"""Package hygiene: convnav never pulls in the physics or recording stacks."""

from __future__ import annotations

import subprocess
import sys


def test_import_convnav_does_not_import_mujoco_or_rerun() -> None:
    code = (
        "import sys, convnav, convnav.cli, convnav.simulate, convnav.divergence, convnav.plan;"
        "bad = [m for m in ('mujoco', 'rerun') if m in sys.modules];"
        "print(','.join(bad)); sys.exit(1 if bad else 0)"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_validation_is_importable() -> None:
    import validation

    assert validation.__doc__
