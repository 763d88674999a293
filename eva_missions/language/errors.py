"""Diagnostics and the exception that carries them.

Every user-facing problem in a mission file is reported as a :class:`Diagnostic` pinned to a
1-based ``line:col`` in a named file, in the ``file:line:col: message`` form that editors and
CI logs understand.  A :class:`MissionError` carries one or more of them so that a compiler
can report every problem it found in one go instead of stopping at the first.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass, replace

# C0 controls (tab and newline included: a diagnostic is one line), DEL, C1 controls, and
# the bidirectional overrides that reorder what a terminal or editor shows ("Trojan source").
_UNPRINTABLE = re.compile("[\x00-\x1f\x7f-\x9f\u061c\u200e\u200f\u202a-\u202e\u2066-\u2069]")
_NAMED = {"\t": "\\t", "\n": "\\n", "\r": "\\r"}


def printable(text: object) -> str:
    """``text`` safe to print on a terminal: control characters written as escapes.

    Mission data (names, keys, ids, messages) is untrusted: an ``ESC`` byte reaching a
    terminal can move the cursor, erase lines, set the window title or forge a result
    line. Each control character becomes ``\\t``, ``\\n``, ``\\r``, ``\\x1b`` or ``\\u202e``,
    a literal backslash stays as it is.
    """
    return _UNPRINTABLE.sub(_escape, str(text))


def _escape(match: re.Match[str]) -> str:
    char = match.group()
    named = _NAMED.get(char)
    if named is not None:
        return named
    code = ord(char)
    return f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}"


@dataclass(frozen=True)
class Site:
    """A place in a file: where an ``include`` names the file a problem is in."""

    file: str
    line: int
    col: int

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.col}"


INCLUDED_HERE = "in the file included here: "


@dataclass(frozen=True)
class Diagnostic:
    """One problem at one place: ``file`` name, 1-based ``line`` and ``col``, one-line text.

    ``included_from``: for a problem inside an included file, the ``include`` lines that
    lead to it, starting in the file the user named. It is written first, as compilers
    write "in file included from", so the line still starts with a place in the user's
    file: ``a.yaml:4:16: in the file included here: b.yaml:3:5: message``.
    """

    file: str
    line: int
    col: int
    message: str
    included_from: tuple[Site, ...] = ()

    @property
    def origin(self) -> Site:
        """Where the problem shows in the file the user named (its first place)."""
        if self.included_from:
            return self.included_from[0]
        return Site(self.file, self.line, self.col)

    def with_chain(self, sites: tuple[Site, ...]) -> Diagnostic:
        return replace(self, included_from=sites)

    def __str__(self) -> str:
        chain = "".join(f"{site}: {INCLUDED_HERE}" for site in self.included_from)
        return printable(f"{chain}{self.file}:{self.line}:{self.col}: {self.message}")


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
