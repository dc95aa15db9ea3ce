"""Fixtures shared across test modules."""

from __future__ import annotations

import pytest

from convnav.topt import Topt
from tests.problems import PAPER


@pytest.fixture(scope="session")
def topt() -> Topt:
    """One T-OPT solver on the paper hill for the whole session, so that each NLP shape
    is compiled once however many modules solve it."""
    return Topt(PAPER)
