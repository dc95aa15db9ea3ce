"""Fixtures shared across test modules."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest
from hypothesis import settings

from convnav.ccache import SPLINE_ENV
from convnav.topt import Topt
from tests.problems import PAPER

# Property tests draw their examples from a fixed seed, like every other random draw here, so
# that a failure on one machine is the same failure on the next; ``--hypothesis-seed`` or the
# "explore" profile (HYPOTHESIS_PROFILE=explore) searches afresh.
settings.register_profile("fixed", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "fixed"))


@pytest.fixture(scope="session")
def topt() -> Topt:
    """One T-OPT solver on the paper hill for the whole session, so that each NLP shape
    is compiled once however many modules solve it."""
    return Topt(PAPER)


@pytest.fixture(scope="session", autouse=True)
def spline_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """The compiled grid-hill spline (on by default, ``convnav.cspline``) builds into a
    folder of the session's own, not the user's ~/.cache, unless $CONVNAV_SPLINE_CODEGEN
    says otherwise; commands run as subprocesses inherit it."""
    if SPLINE_ENV in os.environ:
        yield
        return
    # a folder that does not exist yet, so that it is made with mode 700 whatever the umask
    os.environ[SPLINE_ENV] = str(tmp_path_factory.mktemp("spline") / "cache")
    try:
        yield
    finally:
        os.environ.pop(SPLINE_ENV, None)
