"""Fixtures shared across test modules."""

from __future__ import annotations

import os

import pytest
from hypothesis import settings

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
