"""One wall-clock deadline for a whole T-OPT solve.

A T-OPT method's ``time_limit`` bounds the wall time of everything it runs: building the
NLPs (on a DEM the NLP by cell builds in 6-17 s, once per shape and process), every IPOPT
phase, the refinements on rough ground and the retry from B-RRT
(``convnav.methods.solve_topt``). Before, each IPOPT run got the limit (or what its phase
left) counted from when it started, so builds, re-aiming and the retry came on top: m8 on
the Jacksboro crop took 110-190 s of wall time against its 60 s.

``Topt.solve`` opens the deadline; each backend run is given what is left of it
(``capped_limit``), and a run with too little left is not started (status ``time_limit``).
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterator
from dataclasses import replace

from convnav.topt.problem import ToptOptions
from convnav.topt.result import Status

# s: under this much left no backend run starts (an IPOPT run needs its NLP's functions and
# at least a few iterations to be of use)
MIN_RUN_S = 1.0
STEP_S = 5.0  # limits above it are rounded down to whole steps: solvers are cached per limit


class Deadline:
    """A point in wall time, ``seconds`` from now."""

    def __init__(self, seconds: float) -> None:
        self.end = time.perf_counter() + seconds

    def left(self) -> float:
        """Seconds left (negative once passed)."""
        return self.end - time.perf_counter()


def capped_limit(limit: float, left: float) -> float | None:
    """The time limit for a backend run: ``limit``, or what is ``left`` of the deadline when
    that is less, rounded down to whole STEP_S steps (whole seconds under STEP_S) so that
    few solver objects are built; None when under MIN_RUN_S is left."""
    if left >= limit:
        return limit
    if left < MIN_RUN_S:
        return None
    step = STEP_S if left >= STEP_S else 1.0
    return step * math.floor(left / step)


class Clock:
    """The deadline of the solve in progress on one ``Topt``: ``running(seconds)`` opens it
    for the outermost solve (a solve inside another keeps the outer one's), ``within``
    gives a backend run what is left of it."""

    def __init__(self) -> None:
        self.deadline: Deadline | None = None

    @contextlib.contextmanager
    def running(self, seconds: float) -> Iterator[None]:
        """The deadline ``seconds`` from now, for the body (unless one is open already)."""
        outer = self.deadline is None
        if outer:
            self.deadline = Deadline(seconds)
        try:
            yield
        finally:
            if outer:
                self.deadline = None

    def within(self, options: ToptOptions, skip: tuple[Status, str] | None
               ) -> tuple[ToptOptions, tuple[Status, str] | None]:
        """``options`` with their time limit cut to what is left of the deadline, and
        ``skip`` (a backend run's (status, reason) not to run), set to ``time_limit`` when
        too little is left to start one."""
        if self.deadline is None or skip is not None:
            return options, skip
        limit = capped_limit(options.time_limit, self.deadline.left())
        if limit is None:
            return options, (Status.TIME_LIMIT, "the time limit ran out before this run "
                                                "(NLP builds and earlier runs included)")
        if limit < options.time_limit:
            options = replace(options, time_limit=limit)
        return options, None
