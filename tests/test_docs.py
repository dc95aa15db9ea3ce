"""Docs that cannot rot: every example in README.md and docs/*.md runs, and its output is
checked where it is shown.

An example is a fenced block tagged ``console`` or ``python``:

* ``console``: lines starting with ``$ `` are shell commands (run by bash in a temporary
  folder that the file's examples share, with this interpreter's bin/ first on PATH, so
  ``convnav`` and ``python`` are the installed ones); every command must exit 0. The other
  lines are output, and each must match a line the commands printed, with every number
  allowed to differ (timings, iteration counts) and ``...`` standing for anything.
* ``python``: executed in order, the file's blocks sharing one namespace and folder.

A block preceded by ``<!-- example: ci -->`` runs only where CONVNAV_DOCS_CI=1 (the CI step
in .ci/run): the physics examples, 10-40 s each, which would take make test past its time
budget, and which test_compare.py and test_imperfections.py check in the suite. Untagged
blocks are not examples: command synopses, formats, and the long runs (hours) that printed
the stored results, each listed in docs/results.md with its date and machine.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FILES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
CI_ONLY = "<!-- example: ci -->"
NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


@dataclass(frozen=True)
class Example:
    kind: str
    code: str
    expected: tuple[str, ...]
    line: int
    ci_only: bool


def examples(path: Path) -> list[Example]:
    """The examples of one Markdown file, in order."""
    out: list[Example] = []
    lines = path.read_text(encoding="utf-8").splitlines()
    i = 0
    while i < len(lines):
        m = re.match(r"^```(\w*)\s*$", lines[i])
        if not m:
            i += 1
            continue
        start, kind = i, m.group(1)
        j = i + 1
        while j < len(lines) and lines[j].strip() != "```":
            j += 1
        body = lines[start + 1:j]
        prev = next((ln for ln in reversed(lines[:start]) if ln.strip()), "")
        if kind in ("console", "python"):
            if kind == "python":
                out.append(Example(kind, "\n".join(body), (), start + 1, prev == CI_ONLY))
            else:
                cmds, expected, cont = [], [], False
                for ln in body:
                    if ln.startswith("$ ") or cont:
                        text = ln[2:] if ln.startswith("$ ") and not cont else ln
                        cmds.append(text)
                        cont = ln.endswith("\\")
                    else:
                        expected.append(ln)
                out.append(Example(kind, "\n".join(cmds), tuple(expected), start + 1,
                                   prev == CI_ONLY))
        i = j + 1
    return out


def _pattern(line: str) -> re.Pattern[str]:
    parts = re.split(rf"({NUMBER}|\.\.\.)", line.strip())
    rx = "".join(NUMBER if re.fullmatch(NUMBER, p) else ".*" if p == "..." else re.escape(p)
                 for p in parts if p)
    return re.compile(rf"^\s*{rx}\s*$")


def _run(ex: Example, where: Path, namespace: dict[str, object], name: str) -> None:
    at = f"{name}:{ex.line}"
    if ex.kind == "python":
        cwd = os.getcwd()
        os.chdir(where)
        try:
            exec(compile(ex.code, at, "exec"), namespace)
        finally:
            os.chdir(cwd)
        return
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}"
           f"{os.environ.get('PATH', '')}", "MPLBACKEND": "Agg"}
    proc = subprocess.run(["bash", "-e", "-o", "pipefail", "-c", ex.code], cwd=where,
                          env=env, capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0, f"{at}: exit {proc.returncode}\n{proc.stdout}{proc.stderr}"
    printed = [ln.rstrip() for ln in (proc.stdout + proc.stderr).splitlines()]
    for want in ex.expected:
        if want.strip():
            pat = _pattern(want)
            assert any(pat.match(ln) for ln in printed), (
                f"{at}: no output line matches {want!r}; printed:\n" + "\n".join(printed))


def _files_with_examples(ci: bool) -> list[Path]:
    return [p for p in FILES if any(e.ci_only == ci for e in examples(p))]


@pytest.mark.parametrize("path", _files_with_examples(False), ids=lambda p: p.name)
def test_examples_run(path: Path, tmp_path: Path) -> None:
    ns: dict[str, object] = {"__name__": "__docs__"}
    ci = os.environ.get("CONVNAV_DOCS_CI") == "1"
    for ex in examples(path):
        if ex.ci_only and not ci:
            continue
        _run(ex, tmp_path, ns, path.name)


def test_the_parser_reads_commands_output_and_markers(tmp_path: Path) -> None:
    doc = tmp_path / "x.md"
    doc.write_text("text\n\n```console\n$ echo a 1.5 \\\n  b\nc 2.0 d\n```\n\n"
                   f"{CI_ONLY}\n```python\nx = 1\n```\n```\nnot run\n```\n")
    got = examples(doc)
    assert [(e.kind, e.ci_only) for e in got] == [("console", False), ("python", True)]
    assert got[0].code == "echo a 1.5 \\\n  b" and got[0].expected == ("c 2.0 d",)
    assert _pattern("c 2.0 d ...").match("c -3e-4 d and more")
    assert not _pattern("c 2.0 d").match("c x d")


def test_a_wrong_output_fails(tmp_path: Path) -> None:
    ex = Example("console", "echo convnav 7", ("convnav 7 units",), 1, False)
    with pytest.raises(AssertionError, match="no output line matches"):
        _run(ex, tmp_path, {}, "x.md")
