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
# On rough ground each run is followed by re-aiming its segments (convnav.reshoot); a
# run is given what is left less this multiple of the slowest re-aiming so far. Measured on
# the Jacksboro crop, m2 pair 0: 2.65 s after the feasibility phase, 5.92 s after the cost
# phase (2.2x; its path turns further from the first's), and the executed-end check 1.7 s.
# The re-aiming may use the solve's reserve but END_CHECK_S of it: there it stops whatever
# the prediction (the plan is then not followed, and says so). 2.5 kept m1 from its
# refinements where one re-aiming took 8.4 s (21 s of 60 held back; experiment pair 5).
FINISH_FACTOR = 1.5
END_CHECK_S = 2.5  # s of the reserve kept for the executed-end check after the re-aiming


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


def build_units(options: ToptOptions) -> int:
    """What an NLP's build time grows with: waypoints times RK4 substeps squared. On the
    Jacksboro crop (NLP by cell, N = 50) m8's two NLPs built in 5.2 and 9.5 s at 2
    substeps and 20.3 and 21.7 s at 4 (3.9x and 2.3x): squared is the safe side."""
    return options.grid.n * options.rk4_substeps ** 2


class Clock:
    """The deadline of the solve in progress on one ``Topt``: ``running(seconds)`` opens it
    for the outermost solve (a solve inside another keeps the outer one's), ``within``
    gives a backend run what is left of it."""

    def __init__(self) -> None:
        self.deadline: Deadline | None = None
        self.build_rate = 0.0  # s per unit (build_units): the slowest NLP build so far
        self.finish_s = 0.0  # s: the slowest re-aiming after a run so far
        self.reserve = 0.0  # s: kept back after the deadline (``running``)

    def left(self) -> float:
        """Seconds left of the deadline (inf without one)."""
        return math.inf if self.deadline is None else self.deadline.left()

    def left_to_finish(self) -> float:
        """Seconds a re-aiming may still take: the deadline and the reserve but
        END_CHECK_S of it (inf without a deadline)."""
        return self.left() + max(self.reserve - END_CHECK_S, 0.0)

    def finished(self, seconds: float) -> float:
        """Note a re-aiming after a run that took ``seconds``; returns ``seconds``."""
        self.finish_s = max(self.finish_s, seconds)
        return seconds

    def _for_runs(self) -> float:
        """What is left for a run: the deadline less the predicted re-aiming after it."""
        return self.left() - FINISH_FACTOR * self.finish_s

    def built(self, seconds: float, options: ToptOptions) -> float:
        """Note an NLP build of ``seconds`` for ``options``' shape; returns ``seconds``."""
        self.build_rate = max(self.build_rate, seconds / build_units(options))
        return seconds

    def affords(self, options: ToptOptions, cached: bool) -> bool:
        """Whether what is left of the deadline covers building ``options``' NLP (none when
        ``cached``; predicted from the slowest build so far, by ``build_units``) and
        MIN_RUN_S of running it. Without a deadline, True."""
        if self.deadline is None:
            return True
        build = 0.0 if cached else self.build_rate * build_units(options)
        return self._for_runs() - build >= MIN_RUN_S

    @contextlib.contextmanager
    def running(self, seconds: float, reserve: float = 0.0) -> Iterator[None]:
        """The deadline ``seconds`` from now less ``reserve`` (kept for what follows the
        last run), for the body (unless one is open already)."""
        outer = self.deadline is None
        if outer:
            self.deadline, self.reserve = Deadline(seconds - reserve), reserve
        try:
            yield
        finally:
            if outer:
                self.deadline, self.finish_s, self.reserve = None, 0.0, 0.0

    def within(self, options: ToptOptions, skip: tuple[Status, str] | None
               ) -> tuple[ToptOptions, tuple[Status, str] | None]:
        """``options`` with their time limit cut to what is left of the deadline, and
        ``skip`` (a backend run's (status, reason) not to run), set to ``time_limit`` when
        too little is left to start one."""
        if self.deadline is None or skip is not None:
            return options, skip
        limit = capped_limit(options.time_limit, self._for_runs())
        if limit is None:
            return options, (Status.TIME_LIMIT, "the time limit ran out before this run "
                                                "(NLP builds and earlier runs included)")
        if limit < options.time_limit:
            options = replace(options, time_limit=limit)
        return options, None
