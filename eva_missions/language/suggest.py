"""The known name nearest a misspelt one: the "did you mean" of every diagnostic."""

from __future__ import annotations

import difflib
from collections.abc import Iterable

CUTOFF = 0.7  # difflib's similarity ratio: 'defualt' ~ 'default', 'tpye' ~ 'type'


def nearest(word: str, choices: Iterable[str], cutoff: float = CUTOFF) -> str | None:
    """The choice closest to ``word``, or None when none is close enough."""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=cutoff)
    return close[0] if close else None


def did_you_mean(word: str, choices: Iterable[str], cutoff: float = CUTOFF) -> str:
    """``"did you mean 'X'? "`` for the nearest choice, else ``""`` (to start a hint)."""
    close = nearest(word, choices, cutoff)
    return f"did you mean '{close}'? " if close else ""
