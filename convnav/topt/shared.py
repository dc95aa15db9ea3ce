"""T-OPT's built NLPs shared by every ``Topt`` on the same hill object in a process."""

from __future__ import annotations

import weakref
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from convnav.topt.nlp import ToptNlp

_SHARED: weakref.WeakKeyDictionary[Any, dict[tuple[object, ...], ToptNlp]] = (
    weakref.WeakKeyDictionary())


def shared_nlps(hill: object) -> dict[tuple[object, ...], ToptNlp]:
    """The NLPs built on this hill object, by shape, shared by every ``Topt`` on it in this
    process (an NLP depends on the hill and the shape alone): built once, not once per
    ``Topt``. A hill that cannot be weakly referenced gets a private dict."""
    try:
        return _SHARED.setdefault(hill, {})
    except TypeError:
        return {}
