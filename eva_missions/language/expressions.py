"""A small, safe expression language for ``check`` nodes, ``when`` guards and templates.

Syntax is a subset of Python expressions, parsed with :func:`ast.parse` and then checked
against a whitelist; evaluation walks the AST itself (nothing is ever compiled to code or
handed to ``eval``).  Allowed:

* literals: numbers, strings, ``True``/``False``/``None`` (also spelled ``true``/``false``/
  ``null``, as in YAML), lists ``[a, b]`` and tuples ``(a, b)``;
* names, looked up in the scope; ``a.b`` and ``a["b"]`` read key ``b`` of a mapping, ``a[0]``
  indexes a list, tuple or string (negative indices count from the end);
* arithmetic ``+ - * / // %`` and unary ``- +`` on numbers (booleans are not numbers here),
  ``+`` on two strings / two lists, ``*`` of a string or list by an integer;
* comparisons ``== != < <= > >=`` (chained as in Python), ``in`` / ``not in``;
* ``and`` / ``or`` / ``not`` with Python semantics (``a or b`` gives ``a`` if truthy, else ``b``);
* calls to ``len min max abs round any all distance`` only, positional arguments only.

Rejected when parsing: names and attributes starting with ``_``, ``**``, bitwise operators,
``is``, lambdas, comprehensions, f-strings, conditional expressions, dict/set literals,
slices, starred or keyword arguments, ``:=``, every other function; sources longer than
:data:`MAX_SOURCE_CHARS` or nested deeper than :data:`MAX_DEPTH`.  Evaluation is
bounded: no exponentiation exists, whole numbers stay within :data:`MAX_INT_BITS`, and
``sequence * n``, ``a + b`` and list literals may produce at most
:data:`MAX_SEQUENCE_ITEMS` items (nested items counted) or :data:`MAX_STRING_CHARS`
characters, and a rendered template is at most :data:`MAX_STRING_CHARS` long, so an
expression cannot hang, exhaust memory or flood the journal.

Scope values are plain data (mappings, lists, tuples, numbers, strings, booleans, None);
anything else can be passed around and compared but never traversed.
"""

from __future__ import annotations

import ast
import math
import re
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

MAX_SOURCE_CHARS = 1000
"""Longest expression source accepted."""
MAX_TEMPLATE_CHARS = 10_000
"""Longest template source accepted."""
MAX_DEPTH = 100
"""Deepest AST nesting accepted (also bounds the evaluator's recursion)."""
MAX_SEQUENCE_ITEMS = 10_000
"""Most items (characters for strings, nested items for lists) that ``*``, ``+`` and list
literals may produce."""
MAX_STRING_CHARS = 10_000
"""Longest string an expression may build (``+``, ``*``) and longest rendered template."""
MAX_ROUND_DIGITS = 15
"""``round(x, n)`` accepts ``-15 <= n <= 15`` (huge ``n`` costs huge powers of ten)."""
MAX_INT_BITS = 128
"""Largest whole number arithmetic takes or makes, in bits (about 3.4e38): Python's
integers have no bound, and products of products reach millions of digits, each
operation then taking seconds."""

_CONSTANT_NAMES: dict[str, Any] = {"true": True, "false": False, "null": None}

_BINARY_OPS: dict[type[ast.operator], str] = {
    ast.Add: "+",
    ast.Sub: "-",
    ast.Mult: "*",
    ast.Div: "/",
    ast.FloorDiv: "//",
    ast.Mod: "%",
}
_FORBIDDEN_BINARY_OPS: dict[type[ast.operator], str] = {
    ast.Pow: "**",
    ast.MatMult: "@",
    ast.LShift: "<<",
    ast.RShift: ">>",
    ast.BitOr: "|",
    ast.BitAnd: "&",
    ast.BitXor: "^",
}
_COMPARE_OPS: dict[type[ast.cmpop], str] = {
    ast.Eq: "==",
    ast.NotEq: "!=",
    ast.Lt: "<",
    ast.LtE: "<=",
    ast.Gt: ">",
    ast.GtE: ">=",
    ast.In: "in",
    ast.NotIn: "not in",
}
_FORBIDDEN_NODES: dict[type[ast.AST], str] = {
    ast.Lambda: "lambda is not allowed",
    ast.ListComp: "comprehensions are not allowed",
    ast.SetComp: "comprehensions are not allowed",
    ast.DictComp: "comprehensions are not allowed",
    ast.GeneratorExp: "comprehensions are not allowed",
    ast.JoinedStr: "f-strings are not allowed",
    ast.FormattedValue: "f-strings are not allowed",
    ast.IfExp: "conditional expressions (x if c else y) are not allowed",
    ast.Dict: "dict literals are not allowed",
    ast.Set: "set literals are not allowed",
    ast.NamedExpr: "assignment expressions (:=) are not allowed",
    ast.Starred: "starred arguments are not allowed",
    ast.Slice: "slices are not allowed",
    ast.Await: "await is not allowed",
    ast.Yield: "yield is not allowed",
    ast.YieldFrom: "yield is not allowed",
}


class ExpressionError(ValueError):
    """An expression or template cannot be parsed or evaluated.

    ``message`` is one line; ``column`` is the 1-based character position in the source
    (the template's source for template parts) where known, else None.
    """

    def __init__(self, message: str, column: int | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.column = column


# --------------------------------------------------------------------------- public API


@dataclass(frozen=True)
class Expression:
    """A parsed, validated expression; ``names`` are the free names it reads from the scope."""

    source: str
    names: frozenset[str]
    _tree: ast.Expression = field(repr=False, compare=False)
    # Column of the source's first non-blank character, less one (its place in a template).
    _offset: int = field(default=0, repr=False, compare=False)

    def evaluate(self, scope: Mapping[str, Any]) -> Any:
        """Value of the expression with names bound by ``scope``; ExpressionError on any fault."""
        evaluator = _Evaluator(self.source, self._offset, scope)
        try:
            return evaluator.eval(self._tree.body)
        except ExpressionError:
            raise
        except (TypeError, ValueError, ArithmeticError, LookupError, RecursionError) as exc:
            reason = " ".join(str(exc).split()) or type(exc).__name__
            raise ExpressionError(f"cannot evaluate '{_short(self.source)}': {reason}") from None


def parse_expression(source: str) -> Expression:
    """Parse and validate ``source``; raises ExpressionError (never anything else)."""
    return _parse(source, offset=0)


@dataclass(frozen=True)
class Template:
    """Text with ``{expression}`` holes; ``{{`` and ``}}`` stand for literal braces.

    ``parts`` alternate literal text (str) and :class:`Expression`; ``names`` is the union of
    the expressions' free names.  Inside a hole, braces within string literals are literal.
    """

    source: str
    parts: tuple[str | Expression, ...]
    names: frozenset[str]

    def render(self, scope: Mapping[str, Any]) -> str:
        """The text with each hole replaced by its value (see :func:`format_value`)."""
        out: list[str] = []
        length = 0
        for part in self.parts:
            text = part if isinstance(part, str) else format_value(part.evaluate(scope))
            length += len(text)
            if length > MAX_STRING_CHARS:
                raise ExpressionError(
                    f"rendered text too long: more than {MAX_STRING_CHARS} characters "
                    "(budget MAX_STRING_CHARS)"
                )
            out.append(text)
        return "".join(out)


def parse_template(source: str) -> Template:
    """Parse ``"text {expr} more"``; raises ExpressionError with template-relative columns."""
    if not isinstance(source, str):
        raise ExpressionError(f"template must be text, got {_kind(source)}")
    if len(source) > MAX_TEMPLATE_CHARS:
        raise ExpressionError(f"template too long (more than {MAX_TEMPLATE_CHARS} characters)")
    parts: list[str | Expression] = []
    text: list[str] = []
    i = 0
    while i < len(source):
        char = source[i]
        if char in "{}" and source.startswith(char * 2, i):
            text.append(char)
            i += 2
        elif char == "}":
            raise ExpressionError(
                f"single '}}' in template at column {i + 1}; write '}}}}' for a literal brace",
                i + 1,
            )
        elif char == "{":
            end = _closing_brace(source, i + 1)
            if end < 0:
                raise ExpressionError(f"unclosed '{{' in template at column {i + 1}", i + 1)
            if not source[i + 1 : end].strip():
                raise ExpressionError(f"empty '{{}}' in template at column {i + 1}", i + 1)
            if text:
                parts.append("".join(text))
                text = []
            parts.append(_parse(source[i + 1 : end], offset=i + 1))
            i = end + 1
        else:
            text.append(char)
            i += 1
    if text:
        parts.append("".join(text))
    names = frozenset().union(*(p.names for p in parts if isinstance(p, Expression)))
    return Template(source, tuple(parts), names)


def format_value(value: Any) -> str:
    """Text for a template hole: finite floats with at most 3 decimals; a mapping as
    ``key=value, ...`` (``{last_failure}`` -> ``node=navigate, reason=invalid_goal, ...``,
    empty values left out); others ``str()``."""
    if isinstance(value, float) and math.isfinite(value):
        text = f"{value:.3f}".rstrip("0").rstrip(".")
        return "0" if text == "-0" else text
    if isinstance(value, dict):
        return ", ".join(
            f"{k}={format_value(v)}" for k, v in value.items() if v not in (None, "", [], {})
        )
    try:
        return str(value)
    except ValueError as exc:  # e.g. an int with more digits than Python will print
        raise ExpressionError(f"cannot format value: {exc}") from None


# --------------------------------------------------------------------------- parsing


def _parse(source: str, offset: int) -> Expression:
    """Parse ``source``; reported columns are shifted by ``offset`` (its place in a template)."""
    if not isinstance(source, str):
        raise ExpressionError(f"expression must be text, got {_kind(source)}")
    if len(source) > MAX_SOURCE_CHARS:
        raise ExpressionError(f"expression too long (more than {MAX_SOURCE_CHARS} characters)")
    body = source.strip()
    if not body:
        raise ExpressionError("empty expression", offset + 1 if offset else None)
    # Leading blanks are an "unexpected indent" to ast.parse; strip them but keep columns true.
    lead = offset + len(source) - len(source.lstrip())
    try:
        with warnings.catch_warnings():
            # "1and x", "'\\d'": warnings today, errors in later Pythons; refuse them now
            # (the parser then raises SyntaxError) rather than print to stderr.
            warnings.simplefilter("error", SyntaxWarning)
            warnings.simplefilter("error", DeprecationWarning)
            tree = ast.parse(body, mode="eval")
    except SyntaxError as exc:
        column = lead + _syntax_column(body, exc)
        reason = exc.msg
        dollar = re.search(r"\$([A-Za-z_][A-Za-z0-9_]*)", body)
        if dollar is not None:  # "$goal.x > 1": the writer's habit from arguments
            column = lead + dollar.start() + 1
            raise ExpressionError(
                f"syntax error at column {column}: names in expressions are written "
                f"without '$' (write '{dollar.group(1)}', not '${dollar.group(1)}')",
                column,
            ) from None
        if not exc.offset and reason == "invalid syntax":  # offset 0: ran out of input
            reason = "unexpected end of expression"
        raise ExpressionError(f"syntax error at column {column}: {reason}", column) from None
    except (ValueError, RecursionError, MemoryError, OverflowError) as exc:
        # null bytes (ValueError), parser stack overflow (MemoryError / RecursionError)
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise ExpressionError(f"invalid expression: {reason}") from None
    names = _Validator(body, lead).check(tree)
    _reject_normalised_names(body, tree, lead)
    return Expression(source, frozenset(names), tree, lead)


def _reject_normalised_names(body: str, tree: ast.AST, lead: int) -> None:
    """Python folds identifiers to NFKC (``ª`` reads as ``a``): a name must be written as
    it is looked up, or a mission would silently read another variable."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            name = node.id
        elif isinstance(node, ast.Attribute):
            name = node.attr
        else:
            continue
        if not name.isascii() or name not in body:
            column = lead + node.col_offset + 1
            raise ExpressionError(f"name at column {column} must be plain ASCII", column)


def _syntax_column(body: str, exc: SyntaxError) -> int:
    """1-based character column in ``body`` of a SyntaxError (ast gives line + offset)."""
    if not exc.offset:  # the parser ran out of input
        return len(body) + 1
    lines = body.splitlines(keepends=True)
    lineno = min(max(exc.lineno or 1, 1), max(len(lines), 1))
    before = sum(len(line) for line in lines[: lineno - 1])
    return before + exc.offset


def _node_column(body: str, lead: int, node: ast.AST) -> int | None:
    """1-based character column of ``node`` (ast col_offset counts UTF-8 bytes per line)."""
    lineno = getattr(node, "lineno", None)
    col_offset = getattr(node, "col_offset", None)
    if lineno is None or col_offset is None:
        return None
    lines = body.splitlines(keepends=True)
    if not 1 <= lineno <= len(lines):
        return None
    line = lines[lineno - 1].encode("utf-8", "surrogatepass")[:col_offset]
    before = sum(len(prev) for prev in lines[: lineno - 1])
    return lead + before + len(line.decode("utf-8", "ignore")) + 1


class _Validator:
    """Whitelist check over the AST; collects the free names."""

    def __init__(self, body: str, lead: int) -> None:
        self._body = body
        self._lead = lead
        self.names: set[str] = set()

    def fail(self, node: ast.AST, message: str) -> ExpressionError:
        return ExpressionError(message, _node_column(self._body, self._lead, node))

    def check(self, tree: ast.Expression) -> set[str]:
        self._visit(tree.body, 1)
        return self.names

    def _visit(self, node: ast.AST, depth: int) -> None:
        if depth > MAX_DEPTH:
            raise self.fail(node, f"expression too deeply nested (more than {MAX_DEPTH} levels)")
        visit = _VALIDATORS.get(type(node))
        if visit is None:
            message = _FORBIDDEN_NODES.get(type(node), f"{type(node).__name__} is not allowed")
            raise self.fail(node, message)
        for child in visit(self, node):
            self._visit(child, depth + 1)

    # Each rule checks one node and returns the children still to be checked.

    def _constant(self, node: ast.Constant) -> list[ast.AST]:
        value = node.value
        if value is None or isinstance(value, (bool, int, float, str)):
            return []
        if isinstance(value, bytes):
            raise self.fail(node, "bytes literals are not allowed")
        if isinstance(value, complex):
            raise self.fail(node, "complex numbers are not allowed")
        raise self.fail(node, "'...' is not allowed")

    def _name(self, node: ast.Name) -> list[ast.AST]:
        if node.id.startswith("_"):
            raise self.fail(node, f"name '{node.id}' is not allowed")
        if node.id not in _CONSTANT_NAMES:
            self.names.add(node.id)
        return []

    def _attribute(self, node: ast.Attribute) -> list[ast.AST]:
        if node.attr.startswith("_"):
            raise self.fail(node, f"attribute '{node.attr}' is not allowed")
        return [node.value]

    def _subscript(self, node: ast.Subscript) -> list[ast.AST]:
        return [node.value, node.slice]

    def _sequence(self, node: ast.List | ast.Tuple) -> list[ast.AST]:
        return list(node.elts)

    def _unary(self, node: ast.UnaryOp) -> list[ast.AST]:
        if isinstance(node.op, ast.Invert):
            raise self.fail(node, "operator '~' is not allowed")
        return [node.operand]

    def _binary(self, node: ast.BinOp) -> list[ast.AST]:
        symbol = _FORBIDDEN_BINARY_OPS.get(type(node.op))
        if symbol is not None:
            raise self.fail(node, f"operator '{symbol}' is not allowed")
        return [node.left, node.right]

    def _boolean(self, node: ast.BoolOp) -> list[ast.AST]:
        return list(node.values)

    def _compare(self, node: ast.Compare) -> list[ast.AST]:
        for op in node.ops:
            if type(op) not in _COMPARE_OPS:
                word = "is not" if isinstance(op, ast.IsNot) else "is"
                raise self.fail(node, f"operator '{word}' is not allowed; use == or !=")
        return [node.left, *node.comparators]

    def _call(self, node: ast.Call) -> list[ast.AST]:
        func = node.func
        if isinstance(func, ast.Attribute):
            raise self.fail(node, f"method calls are not allowed ('.{func.attr}(...)')")
        if not isinstance(func, ast.Name):
            message = _FORBIDDEN_NODES.get(type(func), "only calls to named functions are allowed")
            raise self.fail(func, message)
        spec = _FUNCTIONS.get(func.id)
        if spec is None:
            raise self.fail(node, f"function '{func.id}' is not allowed")
        if node.keywords:
            raise self.fail(node, "keyword arguments are not allowed")
        for arg in node.args:
            if isinstance(arg, ast.Starred):
                raise self.fail(arg, "starred arguments are not allowed")
        spec.check_arity(len(node.args), lambda msg: self.fail(node, msg))
        return list(node.args)


_VALIDATORS: dict[type[ast.AST], Callable[[_Validator, Any], list[ast.AST]]] = {
    ast.Constant: _Validator._constant,
    ast.Name: _Validator._name,
    ast.Attribute: _Validator._attribute,
    ast.Subscript: _Validator._subscript,
    ast.List: _Validator._sequence,
    ast.Tuple: _Validator._sequence,
    ast.UnaryOp: _Validator._unary,
    ast.BinOp: _Validator._binary,
    ast.BoolOp: _Validator._boolean,
    ast.Compare: _Validator._compare,
    ast.Call: _Validator._call,
}


# --------------------------------------------------------------------------- evaluation


class _Evaluator:
    """Recursive AST walk (depth bounded by the validator's MAX_DEPTH)."""

    def __init__(self, source: str, lead: int, scope: Mapping[str, Any]) -> None:
        self._source = source
        self._lead = lead
        self._scope = scope

    def fail(self, node: ast.AST, message: str) -> ExpressionError:
        # The AST was parsed from the stripped source; ``lead`` restores the true columns.
        return ExpressionError(message, _node_column(self._source.strip(), self._lead, node))

    def eval(self, node: ast.AST) -> Any:
        return _EVALUATORS[type(node)](self, node)

    def _constant(self, node: ast.Constant) -> Any:
        return node.value

    def _name(self, node: ast.Name) -> Any:
        if node.id in _CONSTANT_NAMES:
            return _CONSTANT_NAMES[node.id]
        try:
            return self._scope[node.id]
        except KeyError:
            raise self.fail(node, f"unknown name '{node.id}'") from None

    def _attribute(self, node: ast.Attribute) -> Any:
        base = self.eval(node.value)
        if not isinstance(base, Mapping):
            where = _short(ast.unparse(node.value))
            raise self.fail(node, f"cannot read field '{node.attr}' of {_kind(base)} '{where}'")
        try:
            return base[node.attr]
        except KeyError:
            where = _short(ast.unparse(node.value))
            raise self.fail(node, f"no field '{node.attr}' in '{where}'") from None

    def _subscript(self, node: ast.Subscript) -> Any:
        base = self.eval(node.value)
        key = self.eval(node.slice)
        where = _short(ast.unparse(node.value))
        if isinstance(base, Mapping):
            if not (key is None or isinstance(key, (str, int, float))):
                raise self.fail(node, f"cannot use {_kind(key)} as a key of '{where}'")
            try:
                return base[key]
            except KeyError:
                raise self.fail(node, f"no key {key!r} in '{where}'") from None
        if isinstance(base, (list, tuple, str)):
            if not _is_int(key):
                raise self.fail(node, f"index of '{where}' must be an integer, not {_kind(key)}")
            if not -len(base) <= key < len(base):
                message = f"index {key} out of range for '{where}' (length {len(base)})"
                raise self.fail(node, message)
            return base[key]
        raise self.fail(node, f"cannot index {_kind(base)} '{where}'")

    def _list(self, node: ast.List) -> list[Any]:
        return _bounded([self.eval(elt) for elt in node.elts], lambda m: self.fail(node, m))

    def _tuple(self, node: ast.Tuple) -> tuple[Any, ...]:
        items = tuple(self.eval(elt) for elt in node.elts)
        return _bounded(items, lambda m: self.fail(node, m))

    def _unary(self, node: ast.UnaryOp) -> Any:
        operand = self.eval(node.operand)
        if isinstance(node.op, ast.Not):
            return not operand
        if not _is_number(operand):
            symbol = "-" if isinstance(node.op, ast.USub) else "+"
            raise self.fail(node, f"unary '{symbol}' needs a number, not {_kind(operand)}")
        return -operand if isinstance(node.op, ast.USub) else +operand

    def _boolean(self, node: ast.BoolOp) -> Any:
        is_and = isinstance(node.op, ast.And)
        result: Any = None
        for value in node.values:
            result = self.eval(value)
            if bool(result) != is_and:  # 'and' stops at falsy, 'or' at truthy
                return result
        return result

    def _compare(self, node: ast.Compare) -> bool:
        left = self.eval(node.left)
        for op, comparator in zip(node.ops, node.comparators, strict=True):
            right = self.eval(comparator)
            if not _compare(type(op), left, right, lambda msg: self.fail(node, msg)):
                return False
            left = right
        return True

    def _binary(self, node: ast.BinOp) -> Any:
        left = self.eval(node.left)
        right = self.eval(node.right)
        return _arithmetic(type(node.op), left, right, lambda msg: self.fail(node, msg))

    def _call(self, node: ast.Call) -> Any:
        assert isinstance(node.func, ast.Name)  # the validator allows nothing else
        args = [self.eval(arg) for arg in node.args]
        try:
            return _FUNCTIONS[node.func.id].impl(*args)
        except ExpressionError as exc:
            raise self.fail(node, exc.message) from None


_EVALUATORS: dict[type[ast.AST], Callable[[_Evaluator, Any], Any]] = {
    ast.Constant: _Evaluator._constant,
    ast.Name: _Evaluator._name,
    ast.Attribute: _Evaluator._attribute,
    ast.Subscript: _Evaluator._subscript,
    ast.List: _Evaluator._list,
    ast.Tuple: _Evaluator._tuple,
    ast.UnaryOp: _Evaluator._unary,
    ast.BinOp: _Evaluator._binary,
    ast.BoolOp: _Evaluator._boolean,
    ast.Compare: _Evaluator._compare,
    ast.Call: _Evaluator._call,
}

_Fail = Callable[[str], ExpressionError]
_Seq = TypeVar("_Seq", list[Any], tuple[Any, ...])


def _compare(op: type[ast.cmpop], left: Any, right: Any, fail: _Fail) -> bool:
    """One comparison step; Python semantics, type mismatches become ExpressionError."""
    if op in (ast.In, ast.NotIn):
        if not isinstance(right, (str, list, tuple, Mapping)):
            raise fail(f"'in' needs a list, string or mapping on the right, not {_kind(right)}")
        if isinstance(right, str) and not isinstance(left, str):
            raise fail(f"'in <string>' needs a string on the left, not {_kind(left)}")
        try:
            found = left in right
        except TypeError:  # unhashable key for a mapping
            raise fail(f"cannot look up {_kind(left)} in a mapping") from None
        return found if op is ast.In else not found
    if op is ast.Eq:
        return bool(left == right)
    if op is ast.NotEq:
        return bool(left != right)
    try:
        return bool(_ORDERINGS[op](left, right))
    except TypeError:
        symbol = _COMPARE_OPS[op]
        raise fail(f"cannot compare {_kind(left)} and {_kind(right)} with '{symbol}'") from None


_ORDERINGS: dict[type[ast.cmpop], Callable[[Any, Any], Any]] = {
    ast.Lt: lambda a, b: a < b,
    ast.LtE: lambda a, b: a <= b,
    ast.Gt: lambda a, b: a > b,
    ast.GtE: lambda a, b: a >= b,
}


def _arithmetic(op: type[ast.operator], left: Any, right: Any, fail: _Fail) -> Any:
    """One binary operation on numbers (and ``+``/``*`` on strings and lists), bounded."""
    symbol = _BINARY_OPS[op]
    if _is_number(left) and _is_number(right):
        _bounded_int(left, right, op, fail)
        try:
            result = _NUMERIC_OPS[op](left, right)
        except ZeroDivisionError:
            raise fail("division by zero") from None
        except OverflowError:
            raise fail(f"number too large in '{symbol}'") from None
        if isinstance(result, int) and result.bit_length() > MAX_INT_BITS:
            raise fail(_too_large(symbol))
        return result
    if op is ast.Add and _same_sequence_type(left, right):
        if isinstance(left, str):
            if len(left) + len(right) > MAX_STRING_CHARS:
                raise fail(
                    f"string too long: more than {MAX_STRING_CHARS} characters "
                    "(budget MAX_STRING_CHARS)"
                )
            return left + right
        return _bounded(left + right, fail)
    if op is ast.Mult and (_is_sequence(left) and _is_int(right)):
        return _repeat(left, right, fail)
    if op is ast.Mult and (_is_int(left) and _is_sequence(right)):
        return _repeat(right, left, fail)
    raise fail(f"unsupported operand types for '{symbol}': {_kind(left)} and {_kind(right)}")


def _bounded_int(left: Any, right: Any, op: type[ast.operator], fail: _Fail) -> None:
    """Refuse whole-number operands, or a product, beyond MAX_INT_BITS (checked before
    the operation: the product of two huge numbers is itself the cost)."""
    bits = [v.bit_length() for v in (left, right) if isinstance(v, int)]
    if any(b > MAX_INT_BITS for b in bits) or (
        op is ast.Mult and len(bits) == 2 and sum(bits) > MAX_INT_BITS + 1
    ):
        raise fail(_too_large(_BINARY_OPS[op]))


def _too_large(symbol: str) -> str:
    return (
        f"whole number too large in '{symbol}': more than {MAX_INT_BITS} bits (budget MAX_INT_BITS)"
    )


_NUMERIC_OPS: dict[type[ast.operator], Callable[[Any, Any], Any]] = {
    ast.Add: lambda a, b: a + b,
    ast.Sub: lambda a, b: a - b,
    ast.Mult: lambda a, b: a * b,
    ast.Div: lambda a, b: a / b,
    ast.FloorDiv: lambda a, b: a // b,
    ast.Mod: lambda a, b: a % b,
}


def _repeat(sequence: str | list[Any] | tuple[Any, ...], count: int, fail: _Fail) -> Any:
    """``sequence * count`` unless the result would exceed MAX_SEQUENCE_ITEMS items."""
    if count <= 0 or not sequence:
        return sequence[:0]
    if isinstance(sequence, str):  # text: its own budget, in characters
        if len(sequence) * count > MAX_STRING_CHARS:
            raise fail(
                f"result too long: more than {MAX_STRING_CHARS} characters "
                "(budget MAX_STRING_CHARS)"
            )
        return sequence * count
    budget = MAX_SEQUENCE_ITEMS // count
    if _weight(sequence, budget) > budget:
        raise fail(
            f"result too large: more than {MAX_SEQUENCE_ITEMS} items (budget MAX_SEQUENCE_ITEMS)"
        )
    return sequence * count


def _bounded(items: _Seq, fail: _Fail) -> _Seq:
    """``items`` (a new list or tuple) unless it holds more than MAX_SEQUENCE_ITEMS items,
    nested ones counted: ``[a, a, a]`` of a large ``a`` is as large as it prints."""
    if _weight(items, MAX_SEQUENCE_ITEMS) > MAX_SEQUENCE_ITEMS:
        raise fail(
            f"result too large: more than {MAX_SEQUENCE_ITEMS} items (budget MAX_SEQUENCE_ITEMS)"
        )
    return items


def _weight(value: Any, budget: int) -> int:
    """Items in ``value`` counting nested lists/strings/mappings; stops early past ``budget``."""
    total = 0
    stack = [value]
    while stack and total <= budget:
        item = stack.pop()
        if isinstance(item, str):
            total += len(item)
        elif isinstance(item, (list, tuple)):
            total += len(item)
            stack.extend(item)
        elif isinstance(item, Mapping):
            total += len(item)
            stack.extend(item.values())
    return total


# --------------------------------------------------------------------------- functions


@dataclass(frozen=True)
class _Function:
    name: str
    min_args: int
    max_args: int | None
    impl: Callable[..., Any]

    def check_arity(self, count: int, fail: _Fail) -> None:
        if count < self.min_args or (self.max_args is not None and count > self.max_args):
            if self.max_args is None:
                wanted = f"at least {self.min_args}"
            elif self.max_args == self.min_args:
                wanted = str(self.min_args)
            else:
                wanted = f"{self.min_args} to {self.max_args}"
            plural = "" if wanted.split()[-1] == "1" else "s"
            raise fail(f"{self.name}() takes {wanted} argument{plural} ({count} given)")


def _fn_len(value: Any) -> int:
    if not isinstance(value, (str, list, tuple, Mapping)):
        raise ExpressionError(f"len() needs a list, string or mapping, not {_kind(value)}")
    return len(value)


def _extreme(name: str, pick: Callable[..., Any]) -> Callable[..., Any]:
    def impl(*args: Any) -> Any:
        values = args[0] if len(args) == 1 else args
        if not isinstance(values, (list, tuple)):
            raise ExpressionError(f"{name}() of one argument needs a list, not {_kind(values)}")
        if not values:
            raise ExpressionError(f"{name}() of an empty list")
        try:
            return pick(values)
        except TypeError:
            raise ExpressionError(f"{name}() cannot compare these values") from None

    return impl


def _fn_abs(value: Any) -> Any:
    if not _is_number(value):
        raise ExpressionError(f"abs() needs a number, not {_kind(value)}")
    return abs(value)


def _fn_round(value: Any, digits: Any = None) -> Any:
    if not _is_number(value):
        raise ExpressionError(f"round() needs a number, not {_kind(value)}")
    if digits is not None and not (_is_int(digits) and abs(digits) <= MAX_ROUND_DIGITS):
        raise ExpressionError(
            f"round() digits must be an integer from {-MAX_ROUND_DIGITS} to {MAX_ROUND_DIGITS}"
        )
    try:
        return round(value) if digits is None else round(value, digits)
    except (OverflowError, ValueError):  # inf, nan
        raise ExpressionError(f"cannot round {value}") from None


def _truth_test(name: str, test: Callable[[Any], bool]) -> Callable[[Any], bool]:
    def impl(values: Any) -> bool:
        if not isinstance(values, (list, tuple)):
            raise ExpressionError(f"{name}() needs a list, not {_kind(values)}")
        return test(values)

    return impl


def _fn_distance(a: Any, b: Any) -> float:
    pa, pb = _point(a, "first"), _point(b, "second")
    if len(pa) != len(pb):
        raise ExpressionError(f"distance() between points of {len(pa)} and {len(pb)} coordinates")
    return math.dist(pa, pb)


def _point(value: Any, which: str) -> tuple[float, ...]:
    """``[x, y(, z...)]`` or a mapping with numeric ``x`` and ``y`` -> coordinates."""
    if isinstance(value, Mapping):
        coords: Sequence[Any] = [value.get("x"), value.get("y")]
    elif isinstance(value, (list, tuple)) and len(value) >= 2:
        coords = value
    else:
        coords = []
    if not coords or not all(_is_number(c) for c in coords):
        raise ExpressionError(
            f"distance() {which} argument must be [x, y] or a mapping with x and y, "
            f"not {_kind(value)}"
        )
    return tuple(float(c) for c in coords)


_FUNCTIONS: dict[str, _Function] = {
    f.name: f
    for f in (
        _Function("len", 1, 1, _fn_len),
        _Function("min", 1, None, _extreme("min", min)),
        _Function("max", 1, None, _extreme("max", max)),
        _Function("abs", 1, 1, _fn_abs),
        _Function("round", 1, 2, _fn_round),
        _Function("any", 1, 1, _truth_test("any", any)),
        _Function("all", 1, 1, _truth_test("all", all)),
        _Function("distance", 2, 2, _fn_distance),
    )
}


# --------------------------------------------------------------------------- helpers


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_sequence(value: Any) -> bool:
    return isinstance(value, (str, list, tuple))


def _same_sequence_type(left: Any, right: Any) -> bool:
    return _is_sequence(left) and type(left) is type(right)


def _kind(value: Any) -> str:
    """Plain-language type name for messages."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if _is_number(value):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, (list, tuple)):
        return "a list"
    if isinstance(value, Mapping):
        return "a mapping"
    return f"a {type(value).__name__} object"


def _short(text: str, limit: int = 40) -> str:
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _closing_brace(source: str, start: int) -> int:
    """Index of the ``}`` closing a template hole opened before ``start``, or -1.

    Braces inside quoted string literals do not count (backslash escapes honoured).
    """
    quote: str | None = None
    i = start
    while i < len(source):
        char = source[i]
        if quote is not None:
            if char == "\\":
                i += 1
            elif char == quote:
                quote = None
        elif char in "'\"":
            quote = char
        elif char == "}":
            return i
        i += 1
    return -1
