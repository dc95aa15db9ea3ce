"""Package hygiene: one-way dependencies, no private names across packages, small modules,
and convnav never pulls in the physics or recording stacks."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAX_LINES = 400


def _imports(package: str) -> list[tuple[Path, str, list[str]]]:
    """(file, imported module, imported names) for every import in a package's files."""
    out = []
    for path in sorted((ROOT / package).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module:
                out.append((path, node.module, [a.name for a in node.names]))
            elif isinstance(node, ast.Import):
                out.extend((path, a.name, []) for a in node.names)
    return out


def _under(path: Path, folder: str) -> bool:
    return (ROOT / folder) in path.parents


def test_dependencies_run_one_way() -> None:
    bad = []
    for path, module, _ in _imports("convnav") + _imports("validation"):
        rel = path.relative_to(ROOT)
        if _under(path, "convnav") and module.split(".")[0] == "validation":
            bad.append(f"{rel} imports {module} (the library must not know the testbed)")
        if _under(path, "convnav/planners") and module.startswith("convnav.topt"):
            bad.append(f"{rel} imports {module} (planner families must not know each other)")
        if _under(path, "convnav/topt") and module.startswith("convnav.planners"):
            bad.append(f"{rel} imports {module} (planner families must not know each other)")
    assert not bad, "\n".join(bad)


def test_no_private_name_is_taken_across_modules() -> None:
    bad = [f"{p.relative_to(ROOT)}: from {m} import {n}"
           for p, m, names in _imports("convnav") + _imports("validation")
           for n in names if n.startswith("_") and not n.endswith("__")
           and m.split(".")[0] in ("convnav", "validation")]
    assert not bad, "\n".join(bad)


def test_no_module_above_400_lines() -> None:
    sizes = {p.relative_to(ROOT): len(p.read_text(encoding="utf-8").splitlines())
             for pkg in ("convnav", "validation") for p in (ROOT / pkg).rglob("*.py")}
    assert {str(p): n for p, n in sizes.items() if n > MAX_LINES} == {}


def test_import_convnav_does_not_import_mujoco_or_rerun() -> None:
    code = (
        "import sys, convnav, convnav.cli, convnav.simulate, convnav.divergence, convnav.plan,"
        " convnav.experiment, convnav.figures, convnav.topt, convnav.planners.search;"
        "bad = [m for m in ('mujoco', 'rerun', 'validation') if m in sys.modules];"
        "print(','.join(bad)); sys.exit(1 if bad else 0)"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=False, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_the_wheel_lists_every_package_and_ships_the_models() -> None:
    import tomllib

    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]
    listed = set(cfg["setuptools"]["packages"])
    tree = {str(p.parent.relative_to(ROOT)).replace("/", ".")
            for pkg in ("convnav", "validation") for p in (ROOT / pkg).rglob("__init__.py")}
    assert listed == tree | {"validation.models"}
    assert cfg["setuptools"]["package-dir"]["validation.models"] == "models"
    assert sorted(p.name for p in (ROOT / "models").glob("*.xml")) == ["robot_body.xml",
                                                                        "robot_io.xml"]
    assert (ROOT / "LICENSE").is_file()
    assert all((ROOT / pkg / "py.typed").is_file() for pkg in ("convnav", "validation"))


def test_planning_does_not_import_cvxpy() -> None:
    code = ("import sys, convnav.cli, convnav.topt, convnav.topt.backends, convnav.methods;"
            "sys.exit(1 if 'cvxpy' in sys.modules else 0)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=False, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
