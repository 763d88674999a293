"""Diagnostics and the exception that carries them.

Every user-facing problem in a mission file is reported as a :class:`Diagnostic` pinned to a
1-based ``line:col`` in a named file, in the ``file:line:col: message`` form that editors and
CI logs understand.  A :class:`MissionError` carries one or more of them so that a compiler
can report every problem it found in one go instead of stopping at the first.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass


@dataclass(frozen=True)
class Diagnostic:
    """One problem at one place: ``file`` name, 1-based ``line`` and ``col``, one-line text."""

    file: str
    line: int
    col: int
    message: str

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.col}: {self.message}"


class MissionError(Exception):
    """A mission file cannot be used; ``diagnostics`` says why (at least one, in order).

    ``str(error)`` is the diagnostics one per line.
    """

    def __init__(self, diagnostics: Iterable[Diagnostic]) -> None:
        self.diagnostics: list[Diagnostic] = list(diagnostics)
        if not self.diagnostics:
            raise ValueError("MissionError needs at least one diagnostic")
        super().__init__(str(self))

    @classmethod
    def at(cls, file: str, line: int, col: int, message: str) -> MissionError:
        """Shorthand for an error with a single diagnostic."""
        return cls([Diagnostic(file, line, col, message)])

    def __str__(self) -> str:
        return "\n".join(str(d) for d in self.diagnostics)
