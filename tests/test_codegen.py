"""Opt-in compiled T-OPT (convnav.topt.codegen) and RRT kernels (convnav.planners.compiled):
same answers, built once, safe fallback."""

from __future__ import annotations

import hashlib
import os
import shutil
import stat
import subprocess
import warnings
from dataclasses import replace
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest

import convnav.planners.compiled as compiled
import convnav.topt.codegen as codegen
from convnav.ccache import CacheTrustError, verified_library
from convnav.cli import main
from convnav.discretization import Discretization
from convnav.planners.compiled import CompiledKernels
from convnav.topt import Topt
from convnav.topt.codegen import ENV, CodegenWarning, codegen_dir
from convnav.topt.presets import topt_preset
from tests.problems import PAPER

PAIR = ((-1.5, 0.3), (-1.0, 0.9))
# a small NLP, compiled without optimization, so that the test builds in about a second
SMALL = replace(topt_preset("m1"), grid=Discretization(n=5, dt=500.0))


@pytest.fixture
def quick_flags(monkeypatch: pytest.MonkeyPatch) -> None:
    if shutil.which(os.environ.get("CC") or "cc") is None:
        pytest.skip("no C compiler on this machine (the fallback is tested below)")
    monkeypatch.setattr(codegen, "FLAGS", ("-O0", "-fPIC", "-shared"))


def test_compiled_functions_give_the_interpreted_solution_and_are_built_once(
        tmp_path: Path, quick_flags: None, monkeypatch: pytest.MonkeyPatch) -> None:
    plain = Topt(PAPER).solve(*PAIR, SMALL)
    built = Topt(PAPER, codegen=tmp_path).solve(*PAIR, SMALL)
    assert plain.converged and built.converged
    assert built.objective == pytest.approx(plain.objective, rel=1e-10)
    np.testing.assert_allclose(built.positions, plain.positions, atol=1e-10)
    libraries = list(tmp_path.glob("topt-*.so"))
    assert len(libraries) == 1 and not list(tmp_path.glob(".*tmp"))
    stamp = libraries[0].stat().st_mtime_ns

    def no_compiler(*args: object, **kwargs: object) -> None:
        raise AssertionError("a cached library was compiled again")

    monkeypatch.setattr(subprocess, "run", no_compiler)
    again = Topt(PAPER, codegen=tmp_path).solve(*PAIR, SMALL)  # another process's view
    assert again.objective == pytest.approx(plain.objective, rel=1e-10)
    assert libraries[0].stat().st_mtime_ns == stamp
    assert sorted(p.name for p in tmp_path.iterdir()) == [libraries[0].name,
                                                          libraries[0].name + ".sha256"]


def test_without_a_compiler_it_warns_and_solves_interpreted(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CC", "no-such-compiler-convnav")
    with pytest.warns(CodegenWarning, match="no C compiler"):
        res = Topt(PAPER, codegen=tmp_path).solve(*PAIR, SMALL)
    assert res.converged
    assert not list(tmp_path.iterdir())


def test_a_failing_compile_warns_and_leaves_no_library(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(codegen, "FLAGS", ("-fPIC", "-shared", "--no-such-flag-convnav"))
    with pytest.warns(CodegenWarning, match="failed"):
        res = Topt(PAPER, codegen=tmp_path).solve(*PAIR, SMALL)
    assert res.converged
    assert not list(tmp_path.glob("topt-*.so"))


def test_the_cache_directory_comes_from_the_argument_or_the_environment(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(ENV, raising=False)
    assert codegen_dir(None) is None
    monkeypatch.setenv(ENV, str(tmp_path / "env"))
    assert codegen_dir(None) == tmp_path / "env"
    assert codegen_dir(tmp_path / "arg") == tmp_path / "arg"
    monkeypatch.setenv(ENV, "")
    assert codegen_dir(None) is None


def _kernel_outputs(kern: CompiledKernels) -> list[np.ndarray]:
    rng = np.random.default_rng(5)
    q = np.array([-0.4, 1.1])
    theta, powers = rng.uniform(-np.pi, np.pi, 4), rng.uniform(0.0, 2.0, 4)
    box = (-2.0, 2.0, 0.0, 3.0)
    nodes = q + rng.normal(scale=0.01, size=(3, 2))
    out = [*kern.candidates(q, theta, powers, 0.025, np.array([0.3, 2.0]), 1.5, box, 2.0),
           *kern.branches(nodes, theta[:3], np.full(3, 0.02), np.array([0.0, 1.0, 2.0])),
           *kern.steer(nodes, q + np.array([0.012, -0.004]))]
    return [np.asarray(a) for a in out]


def test_compiled_rrt_kernels_give_the_interpreted_numbers_and_are_built_once(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    if shutil.which(os.environ.get("CC") or "cc") is None:
        pytest.skip("no C compiler on this machine (the fallback is tested below)")
    monkeypatch.setattr(compiled, "CODEGEN_FLAGS", ("-O0", "-fPIC", "-shared"))
    plain = _kernel_outputs(CompiledKernels(PAPER))
    built = _kernel_outputs(CompiledKernels(PAPER, codegen=tmp_path))
    for a, b in zip(plain, built, strict=True):
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-14)
    libraries = sorted(tmp_path.glob("rrt-*.so"))
    assert len(libraries) == 3  # candidates, branches and steering at these sizes

    def no_compiler(*args: object, **kwargs: object) -> None:
        raise AssertionError("a cached library was compiled again")

    monkeypatch.setattr(subprocess, "run", no_compiler)
    again = _kernel_outputs(CompiledKernels(PAPER, codegen=tmp_path))
    for a, b in zip(built, again, strict=True):
        np.testing.assert_array_equal(a, b)
    assert sorted(tmp_path.glob("*.so")) == libraries
    assert sorted(tmp_path.glob("*.sha256")) == [p.with_name(p.name + ".sha256")
                                                 for p in libraries]


def test_rrt_kernels_without_a_compiler_warn_once_and_run_interpreted(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CC", "no-such-compiler-convnav")
    kern = CompiledKernels(PAPER, codegen=tmp_path)
    with pytest.warns(CodegenWarning, match="RRT kernel code generation: no C compiler") as w:
        out = _kernel_outputs(kern)
    assert len(w) == 1 and kern.codegen is None and not list(tmp_path.iterdir())
    for a, b in zip(_kernel_outputs(CompiledKernels(PAPER)), out, strict=True):
        np.testing.assert_array_equal(a, b)


def test_the_rrt_kernel_cache_comes_from_the_argument_or_the_environment(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(compiled.ENV, str(tmp_path))
    monkeypatch.setattr(compiled, "CompiledKernels", _Recording)
    monkeypatch.setattr(compiled, "_CACHE", {})  # the process's own kernels stay untouched
    compiled.kernels_for(PAPER, 4)
    compiled.kernels_for(PAPER, 4, codegen=tmp_path / "arg")
    monkeypatch.setenv(compiled.ENV, "")
    compiled.kernels_for(PAPER, 4)
    assert _Recording.seen == [tmp_path, tmp_path / "arg", None]


class _Recording:
    seen: ClassVar[list[Path | None]] = []

    def __init__(self, hill: object, codegen: Path | None = None) -> None:
        self.seen.append(codegen)

    def warm(self, candidates: int) -> None:
        pass


# -- the cache's trust rule (convnav.ccache): nothing is loaded that someone else wrote --------


def _built_library(cache: Path) -> tuple[Path, float]:
    res = Topt(PAPER, codegen=cache).solve(*PAIR, SMALL)
    (library,) = cache.glob("topt-*.so")
    return library, res.objective


def _tiny_library(cache: Path) -> Path | None:
    """A one-line CasADi function through the cache T-OPT and the RRT kernels use
    (``convnav.ccache.compiled_library``): the trust rule at a compile of well under a
    second, where T-OPT's library takes seconds."""
    import casadi as ca

    from convnav.ccache import compiled_library

    x = ca.SX.sym("x")
    f = ca.Function("tiny_sq", [x], [x * x])
    return compiled_library(lambda c: f.generate(c, {"with_header": False}), "tiny_sq.c",
                            "tiny", cache, ("-O0", "-fPIC", "-shared"), "tiny")


def _damage(library: Path, damage: str) -> None:
    good = library.read_bytes()
    if damage == "planted":  # another build (or anyone's bytes) under the digest's name
        library.write_bytes(good[: len(good) // 2] + b"\0" * (len(good) - len(good) // 2))
    elif damage == "empty":
        library.write_bytes(b"")
    elif damage == "no_manifest":
        library.with_name(library.name + ".sha256").unlink()
    elif damage == "foreign_owner":
        if os.geteuid() != 0:
            pytest.skip("changing a file's owner needs root")
        os.chown(library, 12345, -1)
    else:
        library.chmod(0o770)


def _rebuilt_as_before(library: Path, good: bytes) -> None:
    manifest = library.with_name(library.name + ".sha256")
    assert library.read_bytes() == good and library.stat().st_uid == os.geteuid()
    assert manifest.read_text().strip() == hashlib.sha256(good).hexdigest()


def test_a_planted_topt_library_is_rebuilt_not_loaded(tmp_path: Path, quick_flags: None
                                                      ) -> None:
    """End to end through T-OPT: bytes planted under the digest's name are not loaded; the
    library is rebuilt and gives the same solution."""
    library, objective = _built_library(tmp_path)
    good = library.read_bytes()
    _damage(library, "planted")
    with pytest.warns(CodegenWarning, match="is not loaded .*; rebuilding it"):
        again = Topt(PAPER, codegen=tmp_path).solve(*PAIR, SMALL)
    assert again.objective == pytest.approx(objective, rel=1e-10)
    _rebuilt_as_before(library, good)


@pytest.mark.parametrize("damage", ["planted", "empty", "no_manifest", "foreign_owner",
                                    "group_writable"])
def test_a_cached_library_that_is_not_provably_ours_is_rebuilt_not_loaded(
        damage: str, tmp_path: Path, quick_flags: None) -> None:
    library = _tiny_library(tmp_path)
    assert library is not None and library.exists()
    good = library.read_bytes()
    _damage(library, damage)
    with pytest.warns(CodegenWarning, match="is not loaded .*; rebuilding it"):
        assert _tiny_library(tmp_path) == library
    _rebuilt_as_before(library, good)
    with warnings.catch_warnings():  # now it is ours again: loaded without a word
        warnings.simplefilter("error")
        assert _tiny_library(tmp_path) == library


def test_a_cache_directory_others_can_write_is_refused_with_one_line(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    with pytest.raises(CacheTrustError, match="writable by other users"):
        Topt(PAPER, codegen=shared)
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "mine")
    with pytest.raises(CacheTrustError, match="symbolic link"):
        compiled.kernels_for(PAPER, 4, codegen=link)
    monkeypatch.setenv(compiled.ENV, str(shared))
    argv = ["plan", "--method", "b-rrt", "--start", "-1.5", "0.3", "--goal", "-1.4", "0.4",
            "--out", str(tmp_path / "p.json")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "CONVNAV_RRT_CODEGEN" in err and err.count("\n") == 1
    assert not (tmp_path / "p.json").exists() and list(shared.iterdir()) == []


def test_a_relative_cache_path_builds_and_is_reused(
        tmp_path: Path, quick_flags: None, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    res = Topt(PAPER, codegen="rel/cache").solve(*PAIR, SMALL)
    assert res.converged
    (library,) = (tmp_path / "rel" / "cache").glob("topt-*.so")
    assert stat.S_IMODE((tmp_path / "rel" / "cache").stat().st_mode) & 0o077 == 0
    assert verified_library(library) is None
