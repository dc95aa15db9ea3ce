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

PLAN_EXITS = ("exit status: 0 success; 1 a planner ended without a feasible plan (its status "
              "is printed, nothing is written); 2 bad input (one line on stderr, nothing "
              "written); 130 interrupted (finished work is kept)")
PHYSICS_EXITS = ("exit status: 0 every robot stayed valid; 1 some robots tipped, left the "
                 "terrain or went NaN (they are named); 2 bad input (one line on stderr, "
                 "nothing written); 130 interrupted (finished work is kept)")


def subparsers(parser: Parser, **kwargs: Any) -> Any:
    """``parser.add_subparsers`` whose subcommands are Parsers with the parent's exit-status
    epilog."""
    sub = parser.add_subparsers(parser_class=Parser, **kwargs)
    add = sub.add_parser

    def add_parser(name: str, **kw: Any) -> Parser:
        kw.setdefault("exits", parser.exits)
        return add(name, **kw)

    setattr(sub, "add_parser", add_parser)  # noqa: B010
    return sub


class UsageError(ConvnavError):
    """Bad command-line usage; ``prog`` is the (sub)command that saw it, if known."""

    def __init__(self, message: str, prog: str | None = None) -> None:
        super().__init__(message)
        self.prog = prog


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line, raised as UsageError, not printed, and
    that reads ``-2e-1`` as a number rather than as a flag."""

    def __init__(self, *args: Any, exits: str = "", **kwargs: Any) -> None:
        if exits and "epilog" not in kwargs:
            kwargs["epilog"] = exits
        super().__init__(*args, **kwargs)
        self.exits = exits
        self._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")

    def error(self, message: str) -> NoReturn:
        """Raise UsageError(message) for ``prog`` instead of printing usage and exiting."""
        raise UsageError(message, self.prog)


def flag_names(message: str, parser: argparse.ArgumentParser,
               aliases: dict[str, str] | None = None) -> str:
    """A library message with the option fields it names (```p_max```) spelled as the
    command line's flags (``--p-max``) wherever the parser, or any of its subcommands, has
    such a flag; ``aliases`` maps fields whose flag is named otherwise."""
    flags: set[str] = set()
    stack = [parser]
    while stack:
        p = stack.pop()
        for action in p._actions:
            flags.update(o for o in action.option_strings if o.startswith("--"))
            if isinstance(action, argparse._SubParsersAction):
                stack.extend(action.choices.values())

    def spell(m: re.Match[str]) -> str:
        field = m.group(1)
        if aliases and field in aliases:
            return aliases[field]
        flag = "--" + field.replace("_", "-")
        return flag if flag in flags else m.group(0)

    return re.sub(r"`([a-z][a-z0-9_]*)`", spell, message)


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
