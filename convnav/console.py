"""What the command lines (``convnav`` and ``python -m validation``) share: exit codes, the
one-line-error argument parser, number arguments and the live progress display.

Exit codes: ``EXIT_OK`` (0) success; ``EXIT_NOT_FOUND`` (1) a planner ended without a
feasible plan; ``EXIT_ROBOTS_INVALID`` (1) a physics rollout had robots that tipped, left
the terrain or went NaN; ``EXIT_BAD_INPUT`` (2) bad input, with one line on stderr;
``EXIT_INTERRUPTED`` (130) Ctrl-C.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import time
from dataclasses import dataclass, field
from typing import Any, NoReturn

from convnav.errors import ConvnavError

EXIT_OK = 0
EXIT_NOT_FOUND = 1
EXIT_ROBOTS_INVALID = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


class UsageError(ConvnavError):
    """Bad command-line usage; ``prog`` is the (sub)command that saw it, if known."""

    def __init__(self, message: str, prog: str | None = None) -> None:
        super().__init__(message)
        self.prog = prog


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line, raised as UsageError, not printed, and
    that reads ``-2e-1`` as a number rather than as a flag."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")

    def error(self, message: str) -> NoReturn:
        """Raise UsageError(message) for ``prog`` instead of printing usage and exiting."""
        raise UsageError(message, self.prog)


def finite_number(text: str) -> float:
    """An argparse type: a finite float."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return v


@dataclass
class Progress:
    """A live per-group progress line on stderr: done/total, successes, ETA.

    A terminal gets one line rewritten in place (at most once a second); a log file gets a
    line every 10 s and one at the end."""

    totals: dict[str, int]
    done: dict[str, int] = field(default_factory=dict)
    ok: dict[str, int] = field(default_factory=dict)
    start: float = field(default_factory=time.perf_counter)
    new: int = 0
    stream: Any = None
    last: float = 0.0

    def update(self, group: str, success: bool, fresh: bool = True) -> None:
        """Count one finished unit of ``group``; ``fresh`` is False for one found done."""
        self.done[group] = self.done.get(group, 0) + 1
        self.ok[group] = self.ok.get(group, 0) + int(success)
        self.new += int(fresh)
        now = time.perf_counter()
        every = 1.0 if self._tty() else 10.0
        if now - self.last > every or sum(self.done.values()) == sum(self.totals.values()):
            self.last = now
            self.show()

    def line(self) -> str:
        """The progress line: elapsed, ETA from this run's pace, and per group counts."""
        left = sum(self.totals.values()) - sum(self.done.values())
        el = time.perf_counter() - self.start
        eta = el / self.new * left if self.new else math.nan
        parts = [f"{m} {self.done.get(m, 0)}/{n} ok {self.ok.get(m, 0)}"
                 for m, n in self.totals.items()]
        eta_s = f"{eta:.0f}s" if math.isfinite(eta) else "?"
        return f"[{el:.0f}s, ETA {eta_s}] " + " | ".join(parts)

    def show(self) -> None:
        """Write the line: in place on a terminal, as a new line elsewhere."""
        s = self.stream or sys.stderr
        if self._tty():
            s.write("\r" + self.line()[:250] + "\x1b[K")
        else:
            s.write(self.line() + "\n")
        s.flush()

    def close(self) -> None:
        """End the in-place line on a terminal."""
        if self._tty():
            (self.stream or sys.stderr).write("\n")

    def _tty(self) -> bool:
        return bool(getattr(self.stream or sys.stderr, "isatty", lambda: False)())
