"""A small JSON5 reader for zenoh configuration files (no third-party dependency).

It reads what zenoh's own ``DEFAULT_CONFIG.json5`` uses: ``//`` and ``/* */`` comments,
unquoted keys, single- or double-quoted strings, trailing commas, hexadecimal numbers,
leading ``+``, ``.5`` and ``5.``, ``Infinity`` and ``NaN``. Errors are ``JSON5Error`` with
the line and column; the message never quotes the text (a file may hold a password).
"""

from __future__ import annotations

import math
from typing import Any

MAX_DEPTH = 64

_ESCAPES = {"b": "\b", "f": "\f", "n": "\n", "r": "\r", "t": "\t", "v": "\v", "0": "\0"}
_LITERALS: dict[str, Any] = {
    "true": True,
    "false": False,
    "null": None,
    "Infinity": math.inf,
    "NaN": math.nan,
}


class JSON5Error(ValueError):
    """A syntax error; ``str()`` is ``line L column C: what``."""


def loads(text: str) -> Any:
    """The value of a JSON5 document."""
    parser = _Parser(text)
    value = parser.value(0)
    parser.skip()
    if parser.pos < len(text):
        parser.fail("unexpected text after the value")
    return value


class _Parser:
    def __init__(self, text: str) -> None:
        self.text = text
        self.pos = 0

    def fail(self, what: str) -> None:
        line = self.text.count("\n", 0, self.pos) + 1
        column = self.pos - (self.text.rfind("\n", 0, self.pos) + 1) + 1
        raise JSON5Error(f"line {line} column {column}: {what}")

    def skip(self) -> None:
        """Past white space and comments."""
        text = self.text
        while self.pos < len(text):
            char = text[self.pos]
            if char in " \t\r\n\ufeff\u00a0\u2028\u2029":
                self.pos += 1
            elif text.startswith("//", self.pos):
                end = text.find("\n", self.pos)
                self.pos = len(text) if end < 0 else end + 1
            elif text.startswith("/*", self.pos):
                end = text.find("*/", self.pos + 2)
                if end < 0:
                    self.fail("unterminated comment")
                self.pos = end + 2
            else:
                return

    def peek(self) -> str:
        self.skip()
        return self.text[self.pos] if self.pos < len(self.text) else ""

    def value(self, depth: int) -> Any:
        if depth > MAX_DEPTH:
            self.fail(f"nested deeper than {MAX_DEPTH} levels")
        char = self.peek()
        if char == "":
            self.fail("unexpected end of file")
        if char == "{":
            return self.object(depth + 1)
        if char == "[":
            return self.array(depth + 1)
        if char in "'\"":
            return self.string()
        return self.scalar()

    def object(self, depth: int) -> dict[str, Any]:
        self.pos += 1
        result: dict[str, Any] = {}
        while True:
            char = self.peek()
            if char == "}":
                self.pos += 1
                return result
            if char == "":
                self.fail("unexpected end of file")
            key = self.string() if char in "'\"" else self.identifier()
            if key in result:
                self.fail(f"key '{key}' appears twice")
            if self.peek() != ":":
                self.fail("expected ':' after a key")
            self.pos += 1
            result[key] = self.value(depth)
            char = self.peek()
            if char == ",":
                self.pos += 1
            elif char != "}":
                self.fail("expected ',' or '}'")

    def array(self, depth: int) -> list[Any]:
        self.pos += 1
        result: list[Any] = []
        while True:
            if self.peek() == "]":
                self.pos += 1
                return result
            result.append(self.value(depth))
            char = self.peek()
            if char == ",":
                self.pos += 1
            elif char != "]":
                self.fail("expected ',' or ']'")

    def identifier(self) -> str:
        start = self.pos
        while self.pos < len(self.text) and (
            self.text[self.pos].isalnum() or self.text[self.pos] in "_$"
        ):
            self.pos += 1
        if self.pos == start or self.text[start].isdigit():
            self.pos = start
            self.fail("expected a key")
        return self.text[start : self.pos]

    def string(self) -> str:
        quote = self.text[self.pos]
        self.pos += 1
        parts: list[str] = []
        text = self.text
        while True:
            if self.pos >= len(text):
                self.fail("unterminated string")
            char = text[self.pos]
            self.pos += 1
            if char == quote:
                return "".join(parts)
            if char == "\n":
                self.pos -= 1
                self.fail("line break in a string")
            if char != "\\":
                parts.append(char)
                continue
            if self.pos >= len(text):
                self.fail("unterminated string")
            char = text[self.pos]
            self.pos += 1
            if char in _ESCAPES:
                parts.append(_ESCAPES[char])
            elif char in "xu":
                size = 2 if char == "x" else 4
                digits = text[self.pos : self.pos + size]
                if len(digits) != size or any(d not in "0123456789abcdefABCDEF" for d in digits):
                    self.fail("bad escape in a string")
                parts.append(chr(int(digits, 16)))
                self.pos += size
            elif char == "\r":
                if text.startswith("\n", self.pos):
                    self.pos += 1
            elif char not in "\n\u2028\u2029":  # a backslash before a line break continues it
                parts.append(char)

    def scalar(self) -> Any:
        start = self.pos
        while self.pos < len(self.text) and (
            self.text[self.pos].isalnum() or self.text[self.pos] in "+-."
        ):
            self.pos += 1
        word = self.text[start : self.pos]
        sign = -1 if word.startswith("-") else 1
        bare = word[1:] if word[:1] in "+-" else word
        if word in _LITERALS:
            return _LITERALS[word]
        if bare in ("Infinity", "NaN"):
            return sign * _LITERALS[bare]
        try:
            if bare[:2].lower() == "0x":
                return sign * int(bare[2:], 16)
            if bare.isdigit():
                return sign * int(bare)
            if bare and bare[0] in "0123456789.":
                return sign * float(bare)
        except ValueError:
            pass
        self.pos = start
        self.fail("expected a value")
        return None  # not reached: fail raises
