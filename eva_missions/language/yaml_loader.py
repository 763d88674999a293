"""Safe, position-keeping YAML loading for mission files.

:func:`load_yaml` / :func:`load_yaml_text` turn one YAML document into a tree of
:class:`ScalarNode`, :class:`SeqNode` and :class:`MapNode`, each carrying the file name and the
1-based line and column where it starts, so that the mission compiler can point at the exact
spot of every mistake.  ``node.to_python()`` gives the plain data (dict / list / scalars).

PyYAML's SafeLoader does the scanning and parsing (a subclass adds early depth checks); its
recursive composer is replaced by a bounded, iterative one built on the same parser events.
Every problem raises :class:`~eva_missions.language.errors.MissionError`.  Policy:

* Scalars are typed like YAML 1.1 safe loading types them (int, float, bool, None, str), with
  one exception: timestamps (``2024-01-01``) stay strings, so the data is JSON-like.
* Mapping keys must be scalars; a key is always the string **as written** (``on:`` is the key
  ``'on'``, not ``True``; ``1:`` is ``'1'``).  Non-scalar keys and aliases as keys are rejected.
* Duplicate keys, explicit tags (even ``!!str``), merge keys ``<<`` (not supported), recursive
  or undefined aliases, duplicate anchors and more than one document are rejected.
* Bounds: at most :data:`MAX_FILE_BYTES` bytes, :data:`MAX_DEPTH` levels of nesting and
  :data:`MAX_NODES` nodes counted *after* alias expansion ("billion laughs" is refused).  Aliases
  share the anchored node (the tree is a DAG) but the expanded size is what is bounded, so any
  walk over the tree, ``to_python()`` included, is bounded too.
* Files must be UTF-8 text (an optional BOM is dropped) without NUL or control characters.
"""

from __future__ import annotations

import os
import re
import stat
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, NoReturn, Protocol

import yaml
from yaml.constructor import SafeConstructor
from yaml.events import (
    AliasEvent,
    CollectionEndEvent,
    CollectionStartEvent,
    Event,
    MappingStartEvent,
    ScalarEvent,
    StreamEndEvent,
)
from yaml.reader import ReaderError

from .errors import Diagnostic, MissionError

MAX_FILE_BYTES = 1_000_000
"""Largest mission file accepted, in bytes (UTF-8)."""
MAX_DEPTH = 200
"""Deepest nesting of collections accepted (the root collection is level 1)."""
MAX_NODES = 100_000
"""Most nodes (scalars, keys and collections) in a document, counted through aliases."""
# A refusal names its budget (docs/security.md).
_DEPTH = " (budget MAX_DEPTH)"
FILE_TOO_LARGE = f"file too large: more than {MAX_FILE_BYTES} bytes (budget MAX_FILE_BYTES)"
MAX_NUMBER_CHARS = 64
"""Longest plain scalar that is converted to a number (int parsing of long digit runs and
sexagesimal ``1:2:3`` values is super-linear in Python)."""
MAX_SLOW_PARSE_CHARS = 300_000
"""Most characters that PyYAML's pure-Python parser reads in one compilation (the main
file and its includes): it takes the documents libyaml's C parser cannot (a tab in the
text, or a fault to diagnose) at about a tenth of the speed, and 3.3 MB of included
files with a tab in each took 41 s to validate."""


@dataclass
class ParseBudget:
    """What is left of MAX_SLOW_PARSE_CHARS in one compilation."""

    slow_chars: int = MAX_SLOW_PARSE_CHARS


Scalar = int | float | bool | str | None

# Same set as PyYAML's Reader.NON_PRINTABLE, checked up front to report a line:col.
_NON_PRINTABLE = re.compile(
    "[^\x09\x0a\x0d\x20-\x7e\x85\xa0-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]"
)
_YAML_TAG_PREFIX = "tag:yaml.org,2002:"
_TYPED_SCALARS = {
    _YAML_TAG_PREFIX + "null": SafeConstructor.construct_yaml_null,
    _YAML_TAG_PREFIX + "bool": SafeConstructor.construct_yaml_bool,
    _YAML_TAG_PREFIX + "int": SafeConstructor.construct_yaml_int,
    _YAML_TAG_PREFIX + "float": SafeConstructor.construct_yaml_float,
}
_NUMBER_TAGS = {_YAML_TAG_PREFIX + "int", _YAML_TAG_PREFIX + "float"}


# --------------------------------------------------------------------------- node tree


@dataclass(eq=False, slots=True)
class Node:
    """Base of the node tree: where the node starts (``file``, 1-based ``line`` and ``col``)."""

    file: str
    line: int
    col: int

    kind: ClassVar[str] = "node"

    def to_python(self) -> Any:
        """The node as plain data (dict / list / int / float / bool / str / None)."""
        raise NotImplementedError

    def diagnostic(self, message: str) -> Diagnostic:
        """A diagnostic pinned at this node's start."""
        return Diagnostic(self.file, self.line, self.col, message)

    def error(self, message: str) -> MissionError:
        """A MissionError pinned at this node's start (for the caller to raise)."""
        return MissionError([self.diagnostic(message)])


@dataclass(eq=False, slots=True)
class ScalarNode(Node):
    """A scalar: ``value`` typed as YAML 1.1 safe loading would, ``text`` as written (after
    unquoting), ``plain`` true when it was unquoted.  Mapping keys always have ``value == text``."""

    value: Scalar
    text: str
    plain: bool

    kind: ClassVar[str] = "scalar"

    def to_python(self) -> Scalar:
        return self.value


@dataclass(eq=False, slots=True)
class SeqNode(Node):
    """A sequence of nodes."""

    items: tuple[Node, ...]

    kind: ClassVar[str] = "sequence"

    def __iter__(self) -> Iterator[Node]:
        return iter(self.items)

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, index: int) -> Node:
        return self.items[index]

    def to_python(self) -> list[Any]:
        return [item.to_python() for item in self.items]


@dataclass(eq=False, slots=True)
class MapNode(Node):
    """A mapping: ordered ``(key, value)`` pairs, keys are string scalars, unique."""

    pairs: tuple[tuple[ScalarNode, Node], ...]
    _index: dict[str, tuple[ScalarNode, Node]] = field(init=False, repr=False)

    kind: ClassVar[str] = "mapping"

    def __post_init__(self) -> None:
        # Frozen dataclass: the lookup index is derived once, here.
        object.__setattr__(self, "_index", {str(k.value): (k, v) for k, v in self.pairs})

    def __contains__(self, key: object) -> bool:
        return key in self._index

    def __len__(self) -> int:
        return len(self.pairs)

    def keys(self) -> list[str]:
        """The keys in document order."""
        return [str(k.value) for k, _ in self.pairs]

    def items(self) -> Iterator[tuple[str, Node]]:
        """``(key, value node)`` in document order."""
        return ((str(k.value), v) for k, v in self.pairs)

    def get(self, key: str) -> Node | None:
        """The value node for ``key``, or None."""
        pair = self._index.get(key)
        return None if pair is None else pair[1]

    def key_node(self, key: str) -> ScalarNode | None:
        """The key's own node (for diagnostics about the key itself), or None."""
        pair = self._index.get(key)
        return None if pair is None else pair[0]

    def to_python(self) -> dict[str, Any]:
        return {str(k.value): v.to_python() for k, v in self.pairs}


# --------------------------------------------------------------------------- loader


@dataclass(slots=True)
class _Frame:
    """A collection being composed."""

    start: CollectionStartEvent
    is_map: bool
    items: list[Node] = field(default_factory=list)
    keys: list[ScalarNode] = field(default_factory=list)
    pending_key: ScalarNode | None = None
    first_line: dict[str, int] = field(default_factory=dict)
    size: int = 1  # nodes in this subtree, aliases expanded
    height: int = 1  # levels in this subtree

    @property
    def expects_key(self) -> bool:
        return self.is_map and self.pending_key is None


@dataclass(frozen=True)
class _Anchored:
    node: Node
    size: int
    height: int


class _Mark(Protocol):
    """Where an event starts: PyYAML's ``yaml.Mark`` or libyaml's."""

    line: int
    column: int


def _where(mark: _Mark | None) -> tuple[int, int]:
    """1-based line and column of a mark (the parser marks every event it makes)."""
    return (mark.line + 1, mark.column + 1) if mark is not None else (1, 1)


if TYPE_CHECKING:  # the loaders it is mixed into are SafeConstructors
    _ConstructorBase = SafeConstructor
else:
    _ConstructorBase = object


class _Composer(_ConstructorBase):
    """The bounded iterative composer, shared by the loader on PyYAML's Python parser and
    the one on libyaml's C parser (the scanner hooks stay with the Python scanner)."""

    _file: str
    _anchors: dict[str, _Anchored]
    _anchor_lines: dict[str, int]
    _open_anchors: set[str]
    _total: int

    if TYPE_CHECKING:  # the parser and resolver of the loader it is mixed into

        def get_event(self) -> Event: ...
        def peek_event(self) -> Event: ...
        def check_event(self, *choices: Any) -> bool: ...
        def resolve(self, kind: type[yaml.Node], value: str, implicit: Any) -> str: ...

    def _init_composer(self, filename: str) -> None:
        self._file = filename
        self._anchors = {}
        self._anchor_lines = {}
        self._open_anchors = set()
        self._total = 0

    def _fail(self, mark: _Mark | None, message: str) -> NoReturn:
        raise MissionError.at(self._file, *_where(mark), message)

    def compose_mission(self) -> Node:
        """Compose the stream's single document into our node tree."""
        start = self.get_event()  # StreamStartEvent
        if self.check_event(StreamEndEvent):
            self._fail(start.start_mark, "empty mission file")
        self.get_event()  # DocumentStartEvent
        root = self._compose_document_body()
        self.get_event()  # DocumentEndEvent
        if not self.check_event(StreamEndEvent):
            self._fail(self.peek_event().start_mark, "only one YAML document allowed")
        return root

    def _compose_document_body(self) -> Node:
        stack: list[_Frame] = []
        while True:
            event = self.get_event()
            expects_key = bool(stack) and stack[-1].expects_key
            if isinstance(event, CollectionStartEvent):
                self._open_collection(event, stack, expects_key)
                continue
            if isinstance(event, CollectionEndEvent):
                frame = stack.pop()
                node, size, height = self._close_collection(frame)
                anchor = frame.start.anchor
            elif isinstance(event, ScalarEvent):
                self._check_properties(event)
                self._count(1, event.start_mark, via_alias=False)
                node, size, height, anchor = self._scalar(event, expects_key), 1, 1, event.anchor
            elif isinstance(event, AliasEvent):
                if expects_key:
                    self._fail(event.start_mark, "aliases cannot be used as mapping keys")
                node, size, height = self._alias(event, depth=len(stack) + 1)
                anchor = None
            else:  # pragma: no cover - the parser emits nothing else inside a document
                self._fail(event.start_mark, f"unexpected YAML event {type(event).__name__}")
            if anchor is not None:
                self._anchors[anchor] = _Anchored(node, size, height)
                self._open_anchors.discard(anchor)
            if not stack:
                return node
            self._attach(stack[-1], node, size, height)

    def _open_collection(
        self, event: CollectionStartEvent, stack: list[_Frame], expects_key: bool
    ) -> None:
        is_map = isinstance(event, MappingStartEvent)
        if expects_key:
            kind = "mapping" if is_map else "sequence"
            self._fail(event.start_mark, f"mapping keys must be scalars, not a {kind}")
        self._check_properties(event)
        if len(stack) + 1 > MAX_DEPTH:
            self._fail(event.start_mark, f"nesting too deep: more than {MAX_DEPTH} levels{_DEPTH}")
        self._count(1, event.start_mark, via_alias=False)
        if event.anchor is not None:
            self._open_anchors.add(event.anchor)
        stack.append(_Frame(event, is_map))

    def _close_collection(self, frame: _Frame) -> tuple[Node, int, int]:
        line, col = _where(frame.start.start_mark)
        node: Node
        if frame.is_map:
            node = MapNode(self._file, line, col, tuple(zip(frame.keys, frame.items, strict=True)))
        else:
            node = SeqNode(self._file, line, col, tuple(frame.items))
        return node, frame.size, frame.height

    def _attach(self, frame: _Frame, node: Node, size: int, height: int) -> None:
        frame.size += size
        frame.height = max(frame.height, height + 1)
        if not frame.expects_key:
            frame.items.append(node)
            frame.pending_key = None
            return
        assert isinstance(node, ScalarNode)  # guaranteed by _open_collection / alias check
        key = str(node.value)
        first = frame.first_line.get(key)
        if first is not None:
            self._fail_at(node, f"duplicate key '{key}' (first at line {first})")
        frame.first_line[key] = node.line
        frame.keys.append(node)
        frame.pending_key = node

    def _fail_at(self, node: Node, message: str) -> NoReturn:
        raise node.error(message)

    def _check_properties(self, event: ScalarEvent | CollectionStartEvent) -> None:
        if event.tag is not None:
            tag = event.tag
            if tag.startswith(_YAML_TAG_PREFIX):
                tag = "!!" + tag[len(_YAML_TAG_PREFIX) :]
            self._fail(event.start_mark, f"tags are not allowed (found '{tag}')")
        anchor = event.anchor
        if anchor is not None:
            first = self._anchor_lines.get(anchor)
            if first is not None:
                self._fail(
                    event.start_mark, f"duplicate anchor '&{anchor}' (first at line {first})"
                )
            self._anchor_lines[anchor] = _where(event.start_mark)[0]

    def _scalar(self, event: ScalarEvent, is_key: bool) -> ScalarNode:
        mark = event.start_mark
        plain = not event.style  # None from PyYAML's parser, "" from libyaml's
        value: Scalar = event.value
        if is_key:
            if plain and event.value == "<<":
                self._fail(mark, "merge keys '<<' are not supported")
        else:
            value = self._typed_value(event)
        return ScalarNode(self._file, *_where(mark), value, event.value, plain)

    def _typed_value(self, event: ScalarEvent) -> Scalar:
        tag = self.resolve(yaml.ScalarNode, event.value, event.implicit)
        construct = _TYPED_SCALARS.get(tag)
        if construct is None:  # str, and timestamps / '=' / '<<' kept as written
            return event.value
        if tag in _NUMBER_TAGS and len(event.value) > MAX_NUMBER_CHARS:
            self._fail(
                event.start_mark, f"number too long (more than {MAX_NUMBER_CHARS} characters)"
            )
        # (no marks: the constructors of these four tags read none)
        return construct(self, yaml.ScalarNode(tag, event.value))

    def _alias(self, event: AliasEvent, depth: int) -> tuple[Node, int, int]:
        name = event.anchor
        if name in self._open_anchors:
            self._fail(event.start_mark, f"recursive alias '*{name}'")
        anchored = self._anchors.get(name) if name is not None else None
        if anchored is None:
            self._fail(event.start_mark, f"undefined alias '*{name}'")
        if depth + anchored.height - 1 > MAX_DEPTH:
            self._fail(event.start_mark, f"nesting too deep after alias expansion{_DEPTH}")
        self._count(anchored.size, event.start_mark, via_alias=True)
        return anchored.node, anchored.size, anchored.height

    def _count(self, nodes: int, mark: _Mark | None, via_alias: bool) -> None:
        self._total += nodes
        if self._total > MAX_NODES:
            if via_alias:
                self._fail(mark, "document too large after alias expansion (budget MAX_NODES)")
            self._fail(mark, f"document too large: more than {MAX_NODES} nodes (budget MAX_NODES)")


class _MissionLoader(_Composer, yaml.SafeLoader):
    """SafeLoader with depth checks in the scanner and a bounded iterative composer.

    The scanner checks matter because PyYAML looks ahead up to 1024 characters for a possible
    simple key after every ``[``/``{`` at a cost linear in the open flow levels; cutting off at
    :data:`MAX_DEPTH` keeps a 10 000-deep ``[[[[...`` at a few milliseconds.
    """

    def __init__(self, text: str, filename: str) -> None:
        super().__init__(text)
        self._init_composer(filename)

    # -- scanner hooks (block indentation levels + flow levels never exceed node depth)

    def fetch_flow_collection_start(self, token_class: type) -> None:
        mark = self.get_mark()
        super().fetch_flow_collection_start(token_class)
        self._check_scan_depth(mark)

    def add_indent(self, column: int) -> bool:
        added = super().add_indent(column)
        if added:
            # The new block collection starts at ``column`` of the current line (its first
            # key or '-'), not at the ':' being scanned.
            self._check_scan_depth(yaml.Mark(self.name, self.index, self.line, column, None, 0))
        return added

    def _check_scan_depth(self, mark: yaml.Mark) -> None:
        if self.flow_level + len(self.indents) > MAX_DEPTH:
            self._fail(mark, f"nesting too deep: more than {MAX_DEPTH} levels{_DEPTH}")


# --------------------------------------------------------------------------- entry points


_FastMissionLoader: type[_CMissionLoader] | None = None
if hasattr(yaml, "CSafeLoader"):

    class _CMissionLoader(_Composer, yaml.CSafeLoader):
        """The same composer on libyaml's C parser, about ten times faster than PyYAML's
        pure-Python scanner. Used only for documents it composes without any fault: a
        document with any problem is loaded again by ``_MissionLoader``, so every
        diagnostic comes from one place and reads the same."""

        def __init__(self, text: str, filename: str) -> None:
            super().__init__(text)
            self._init_composer(filename)

    _FastMissionLoader = _CMissionLoader


def _fast_compose(text: str, filename: str) -> tuple[Node | None, Exception | None]:
    """The document via the C parser, or None and why (None: it was not tried, as it is
    unavailable or the text has a tab) when anything fails."""
    if _FastMissionLoader is None or "\t" in text:
        return None, None  # libyaml accepts tabs where PyYAML (and so our messages) do not
    loader = _FastMissionLoader(text, filename)
    try:
        return loader.compose_mission(), None
    except (yaml.YAMLError, MissionError, RecursionError, ValueError) as exc:
        return None, exc
    finally:
        loader.dispose()


def _too_slow(text: str, filename: str, fault: Exception | None) -> MissionError:
    """A document too large for the slow parser: the C parser's own fault where it found
    one, else the first tab (the reason the C parser was not used)."""
    if "\t" in text:
        line, col = _line_col(text, text.find("\t"))
        return MissionError.at(
            filename,
            line,
            col,
            "a tab here, and more YAML with tabs in this mission and its includes than "
            f"the careful parser reads ({MAX_SLOW_PARSE_CHARS} characters, budget "
            "MAX_SLOW_PARSE_CHARS): use spaces",
        )
    if isinstance(fault, MissionError):
        return fault
    mark = getattr(fault, "problem_mark", None)
    if mark is not None:
        problem = getattr(fault, "problem", None) or "invalid YAML"
        return MissionError.at(
            filename, mark.line + 1, mark.column + 1, f"YAML syntax error: {problem}"
        )
    why = type(fault).__name__ if fault is not None else "no fast parser"
    return MissionError.at(filename, 1, 1, f"cannot read this YAML ({why})")


def load_yaml(
    path: str | Path, what: str = "mission file", budget: ParseBudget | None = None
) -> Node:
    """Read and load the YAML file at ``path`` (``what`` it is, for the messages); raises
    MissionError (the file named in it). ``budget``: the compilation's (else its own)."""
    name = str(path)
    try:
        mode = os.stat(path).st_mode
        if not stat.S_ISREG(mode):
            why = "a folder, not a file" if stat.S_ISDIR(mode) else "not a file"
            raise MissionError.at(name, 1, 1, f"cannot read {what} '{name}': {why}")
        with open(path, "rb") as stream:
            # Read one byte past the limit, never the whole of a huge or endless file.
            data = stream.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        reason = exc.strerror or str(exc)
        raise MissionError.at(name, 1, 1, f"cannot read {what} '{name}': {reason}") from None
    if len(data) > MAX_FILE_BYTES:
        raise MissionError.at(name, 1, 1, FILE_TOO_LARGE)
    return load_yaml_text(_decode(data, name), name, what, budget)


def load_yaml_text(
    text: str, filename: str, what: str = "mission file", budget: ParseBudget | None = None
) -> Node:
    """Load one YAML document from ``text``; diagnostics are reported against ``filename``."""
    if text.startswith("\ufeff"):
        text = text[1:]  # editors do not count a BOM as a column
    _check_text(text, filename, what)
    fast, fault = _fast_compose(text, filename)
    if fast is not None:
        return fast
    budget = budget or ParseBudget()
    if len(text) > budget.slow_chars:
        raise _too_slow(text, filename, fault)
    budget.slow_chars -= len(text)
    loader = _MissionLoader(text, filename)
    try:
        return loader.compose_mission()
    except yaml.MarkedYAMLError as exc:
        raise _syntax_error(exc, text, filename) from None
    except ReaderError as exc:  # pragma: no cover - _check_text screens the same characters
        line, col = _line_col(text, exc.position)
        raise MissionError.at(filename, line, col, f"not a text file ({exc.reason})") from None
    except RecursionError:  # pragma: no cover - nothing here recurses; belt and braces
        raise MissionError.at(filename, 1, 1, "nesting too deep (budget MAX_DEPTH)") from None
    finally:
        loader.dispose()


def _decode(data: bytes, name: str) -> str:
    """UTF-8 (optional BOM) bytes to text, or MissionError pointing at the first bad byte."""
    nul = data.find(b"\0")
    if nul >= 0:
        raise _at_byte(data, nul, name, "not a text file (contains NUL bytes)")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise _at_byte(data, exc.start, name, "not a text file (invalid UTF-8)") from None


def _at_byte(data: bytes, offset: int, name: str, message: str) -> MissionError:
    prefix = data[:offset].decode("utf-8-sig", errors="replace")
    line, col = _line_col(prefix, len(prefix))
    return MissionError.at(name, line, col, message)


def _check_text(text: str, filename: str, what: str) -> None:
    """Size, character set and emptiness checks that PyYAML would report badly or not at all."""
    if len(text) > MAX_FILE_BYTES or len(text.encode("utf-8", "surrogatepass")) > MAX_FILE_BYTES:
        raise MissionError.at(filename, 1, 1, FILE_TOO_LARGE)
    bad = _NON_PRINTABLE.search(text)
    if bad is not None:
        line, col = _line_col(text, bad.start())
        char = bad.group()
        message = (
            "not a text file (contains NUL bytes)"
            if char == "\0"
            else f"not a text file (control character U+{ord(char):04X})"
        )
        raise MissionError.at(filename, line, col, message)
    if not text.strip():
        raise MissionError.at(filename, 1, 1, f"empty {what}")


# PyYAML's wording for the mistakes a mission writer makes most, and what each means.
_SYNTAX_HINTS = {
    "mapping values are not allowed here": (
        "a ': ' inside a plain value starts a mapping; quote the value ('a: b') or put "
        "the mapping on its own lines"
    ),
    "expected <block end>": (
        "this line does not line up with the ones above it (the items of one list, and "
        "the keys of one mapping, start in the same column)"
    ),
}


def _syntax_error(exc: yaml.MarkedYAMLError, text: str, filename: str) -> MissionError:
    mark = exc.problem_mark or exc.context_mark
    line, col = (mark.line + 1, mark.column + 1) if mark is not None else (1, 1)
    problem = exc.problem or "invalid YAML"
    if "'\\t'" in problem and mark is not None:
        lines = text.splitlines()
        before = lines[mark.line][: mark.column] if mark.line < len(lines) else ""
        if before.strip(" \t-"):
            return MissionError.at(
                filename, line, col, "tab character not allowed here; use spaces"
            )
        return MissionError.at(filename, line, col, "tab character in indentation; use spaces")
    if "end of stream" in problem and "quoted scalar" in (exc.context or ""):
        opened = exc.context_mark  # where the string starts: the place to fix
        if opened is not None:
            line, col = opened.line + 1, opened.column + 1
        return MissionError.at(
            filename, line, col, "YAML syntax error: unclosed quote: this string never ends"
        )
    message = f"YAML syntax error: {problem}"
    hint = next((h for start, h in _SYNTAX_HINTS.items() if problem.startswith(start)), None)
    if hint is not None:
        message += f": {hint}"
    elif exc.context and exc.context_mark is not None:
        ctx = exc.context_mark
        message += f" ({exc.context} at line {ctx.line + 1}, column {ctx.column + 1})"
    elif exc.context:
        message += f" ({exc.context})"
    return MissionError.at(filename, line, col, message)


def _line_col(text: str, index: int) -> tuple[int, int]:
    """1-based line and column of character ``index`` in ``text``."""
    line = text.count("\n", 0, index) + 1
    col = index - (text.rfind("\n", 0, index) + 1) + 1
    return line, col
