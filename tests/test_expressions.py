"""The safe expression language: what it evaluates, what it refuses, and templates."""

from __future__ import annotations

import math
import time
from types import MappingProxyType
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from eva_missions.language.expressions import (
    MAX_INT_BITS,
    MAX_SEQUENCE_ITEMS,
    Expression,
    ExpressionError,
    Template,
    format_value,
    parse_expression,
    parse_template,
)

SCOPE: dict[str, Any] = {
    "battery": 42.5,
    "count": 7,
    "name": "eva",
    "target": {"id": "obs-3", "x": 3.0, "y": 4.0, "tags": ["pipe", "valve"], "seen": True},
    "robot": {"pose": {"x": 0.0, "y": 0.0, "yaw": 0.5}},
    "route": [[1.0, -2.3], [2.75, -0.8], [0, 0]],
    "gas": {"ppm": [3, 9, 4], "alarm": False},
    "empty": [],
    "nothing": None,
}


def value(source: str, scope: dict[str, Any] | None = None) -> Any:
    return parse_expression(source).evaluate(SCOPE if scope is None else scope)


# --------------------------------------------------------------------------- evaluation


@pytest.mark.parametrize(
    ("source", "expected"),
    [
        # literals
        ("42", 42),
        ("-2.5", -2.5),
        ("+3", 3),
        ("'text'", "text"),
        ('"text"', "text"),
        ("True", True),
        ("false", False),
        ("null", None),
        ("None", None),
        ("[1, 'a', [2]]", [1, "a", [2]]),
        ("(1, 2)", (1, 2)),
        ("()", ()),
        # arithmetic
        ("1 + 2 * 3", 7),
        ("(1 + 2) * 3", 9),
        ("7 / 2", 3.5),
        ("7 // 2", 3),
        ("-7 // 2", -4),
        ("7 % 3", 1),
        ("count - 10", -3),
        ("-battery", -42.5),
        ("'ab' + 'cd'", "abcd"),
        ("[1] + [2]", [1, 2]),
        ("'ab' * 3", "ababab"),
        ("2 * [0]", [0, 0]),
        ("'x' * 0", ""),
        ("[1] * -3", []),
        # comparisons
        ("battery > 20", True),
        ("battery >= 42.5", True),
        ("battery < 20", False),
        ("count <= 7", True),
        ("count == 7", True),
        ("count != 7", False),
        ("1 < count < 10", True),
        ("1 < count < 5", False),
        ("0 <= battery <= 100 != 3", True),
        ("'pipe' in target.tags", True),
        ("'door' not in target.tags", True),
        ("'id' in target", True),
        ("'va' in 'valve'", True),
        ("[1, 2] == [1, 2]", True),
        ("'a' < 'b'", True),
        ("nothing == null", True),
        # boolean logic (Python semantics)
        ("battery > 20 and not gas.alarm", True),
        ("gas.alarm or battery < 10", False),
        ("nothing or 'default'", "default"),
        ("name and count", 7),
        ("not empty", True),
        ("not not name", True),
        # names, attributes, indexing
        ("name", "eva"),
        ("target.id", "obs-3"),
        ("target['id']", "obs-3"),
        ("robot.pose.yaw", 0.5),
        ("robot['pose'].x", 0.0),
        ("route[1][0]", 2.75),
        ("route[-1]", [0, 0]),
        ("target.tags[count - 6]", "valve"),
        ("name[0]", "e"),
        # functions
        ("len(route)", 3),
        ("len(name)", 3),
        ("len(target)", 5),
        ("min(3, 1, 2)", 1),
        ("max(gas.ppm)", 9),
        ("min([2.5, 1])", 1),
        ("abs(-4)", 4),
        ("round(3.14159, 2)", 3.14),
        ("round(2.7)", 3),
        ("round(1234, -2)", 1200),
        ("any([false, 0, 'x'])", True),
        ("all([1, true])", True),
        ("all([])", True),
        ("distance([0, 0], [3, 4])", 5.0),
        ("distance(robot.pose, target)", 5.0),
        ("distance((1, 1, 1), [1, 1, 3])", 2.0),
        ("distance(route[0], route[2]) > 2", True),
    ],
)
def test_allowed_constructs_evaluate(source: str, expected: Any) -> None:
    result = value(source)
    assert result == expected
    assert type(result) is type(expected)


def test_free_names_are_reported() -> None:
    expr = parse_expression("distance(robot.pose, target) < limit and len(route) > true")
    assert isinstance(expr, Expression)
    assert expr.names == frozenset({"robot", "target", "limit", "route"})
    assert parse_expression("1 + 2").names == frozenset()
    assert parse_expression("min(a, b)").names == frozenset({"a", "b"})


def test_and_or_and_chains_short_circuit() -> None:
    assert value("false and undefined_name") is False
    assert value("true or undefined_name") is True
    assert value("1 > 2 > undefined_name") is False
    with pytest.raises(ExpressionError, match="unknown name 'undefined_name'"):
        value("true and undefined_name")


def test_scope_may_be_any_mapping_and_is_not_modified() -> None:
    scope = MappingProxyType({"a": {"b": [1, 2]}})
    assert value("a.b[1] + 1", scope) == 3  # type: ignore[arg-type]
    data = {"xs": [1, 2]}
    value("xs + [3]", data)
    assert data == {"xs": [1, 2]}


def test_whitespace_and_line_breaks_inside_brackets() -> None:
    assert value("  battery > 20  ") is True
    assert value("(battery >\n 20)") is True


def test_expressions_are_reusable_and_comparable() -> None:
    expr = parse_expression("count * 2")
    assert expr.evaluate({"count": 2}) == 4
    assert expr.evaluate({"count": 5}) == 10
    assert expr == parse_expression("count * 2")
    assert hash(expr) == hash(parse_expression("count * 2"))


# --------------------------------------------------------------------------- refused at parse


@pytest.mark.parametrize(
    ("source", "message"),
    [
        # reaching into Python
        ("().__class__.__bases__", "attribute '__bases__' is not allowed"),
        ("().__class__", "attribute '__class__' is not allowed"),
        ("name.__len__", "attribute '__len__' is not allowed"),
        ("target._private", "attribute '_private' is not allowed"),
        ("__builtins__", "name '__builtins__' is not allowed"),
        ("_", "name '_' is not allowed"),
        ("__import__('os')", "function '__import__' is not allowed"),
        ("open('x')", "function 'open' is not allowed"),
        ("getattr(name, 'upper')", "function 'getattr' is not allowed"),
        ("eval('1')", "function 'eval' is not allowed"),
        ("type(name)", "function 'type' is not allowed"),
        ("name.upper()", "method calls are not allowed"),
        ("[].append(1)", "method calls are not allowed"),
        ("(lambda: 1)()", "lambda is not allowed"),
        ("lambda: 1", "lambda is not allowed"),
        ("route[0](1)", "only calls to named functions are allowed"),
        # constructs outside the whitelist
        ("[x for x in route]", "comprehensions are not allowed"),
        ("{x for x in route}", "comprehensions are not allowed"),
        ("{k: 1 for k in route}", "comprehensions are not allowed"),
        ("any(x for x in route)", "comprehensions are not allowed"),
        ("f'{name}'", "f-strings are not allowed"),
        ("(y := 1)", "assignment expressions (:=) are not allowed"),
        ("len(*route)", "starred arguments are not allowed"),
        ("[*route]", "starred arguments are not allowed"),
        ("round(x, ndigits=2)", "keyword arguments are not allowed"),
        ("1 if name else 2", "conditional expressions (x if c else y) are not allowed"),
        ("{'a': 1}", "dict literals are not allowed"),
        ("{1, 2}", "set literals are not allowed"),
        ("route[0:2]", "slices are not allowed"),
        ("b'bytes'", "bytes literals are not allowed"),
        ("2j", "complex numbers are not allowed"),
        ("...", "'...' is not allowed"),
        ("nothing is None", "operator 'is' is not allowed; use == or !="),
        ("nothing is not None", "operator 'is not' is not allowed; use == or !="),
        # unbounded arithmetic
        ("9**9**9", "operator '**' is not allowed"),
        ("'a'*10**9", "operator '**' is not allowed"),
        ("1 << 100000", "operator '<<' is not allowed"),
        ("1 | 2", "operator '|' is not allowed"),
        ("~1", "operator '~' is not allowed"),
        # arity
        ("len(1, 2)", "len() takes 1 argument (2 given)"),
        ("distance([0, 0])", "distance() takes 2 arguments (1 given)"),
        ("round()", "round() takes 1 to 2 arguments (0 given)"),
        ("max()", "max() takes at least 1 argument (0 given)"),
        # syntax and size
        ("", "empty expression"),
        ("   ", "empty expression"),
        ("battery >", "syntax error at column 10: unexpected end of expression"),
        ("(1 + 2", "syntax error at column 1: '(' was never closed"),
        ("x = 1", "syntax error at column"),
        ("1and x", "syntax error at column 1: invalid decimal literal"),
        ("'\\d'", "syntax error at column 1: invalid escape sequence"),
        ("a\x00b", "null bytes"),
        ("1 + " * 400 + "1", "expression too long (more than 1000 characters)"),
        ("(" * 300 + "1" + ")" * 300, "syntax error at column"),
        ("-" * 150 + "1", "expression too deeply nested (more than 100 levels)"),
        ("x" + ".a" * 150, "expression too deeply nested (more than 100 levels)"),
    ],
)
def test_refused_at_parse_time(source: str, message: str) -> None:
    with pytest.raises(ExpressionError) as info:
        parse_expression(source)
    assert message in info.value.message
    assert str(info.value) == info.value.message
    assert "\n" not in info.value.message
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize(
    ("source", "column"),
    [
        ("battery > ", 10),
        ("  battery > ", 12),
        ("battery > > 3", 11),
        ("  a ! b", 5),
        ("1 + open('x')", 5),
        ("target.__class__", 1),
        ("a + b.__dict__", 5),
        ("'é' + open(1)", 7),
        ("(1 +\n 2 ** 3)", 7),
    ],
)
def test_parse_errors_carry_the_column(source: str, column: int) -> None:
    with pytest.raises(ExpressionError) as info:
        parse_expression(source)
    assert info.value.column == column


def test_non_text_source_is_refused() -> None:
    with pytest.raises(ExpressionError, match="expression must be text, got a number"):
        parse_expression(42)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- refused at run time


class Opaque:
    """An object that is not plain data; it must never be traversed."""

    secret = "hidden"

    def __getitem__(self, key: Any) -> Any:  # pragma: no cover - must never be called
        raise AssertionError("an Opaque object was indexed")


@pytest.mark.parametrize(
    ("source", "message"),
    [
        ("unknown", "unknown name 'unknown'"),
        ("target.nope", "no field 'nope' in 'target'"),
        ("target['nope']", "no key 'nope' in 'target'"),
        ("name.upper", "cannot read field 'upper' of a string 'name'"),
        ("[].append", "cannot read field 'append' of a list '[]'"),
        ("count.real", "cannot read field 'real' of a number 'count'"),
        ("obj.secret", "cannot read field 'secret' of a Opaque object 'obj'"),
        ("obj['secret']", "cannot index a Opaque object 'obj'"),
        ("route[3]", "index 3 out of range for 'route' (length 3)"),
        ("route[-4]", "index -4 out of range for 'route' (length 3)"),
        ("route['a']", "index of 'route' must be an integer, not a string"),
        ("route[true]", "index of 'route' must be an integer, not a boolean"),
        ("target[[1]]", "cannot use a list as a key of 'target'"),
        ("nothing.x", "cannot read field 'x' of null 'nothing'"),
        ("count[0]", "cannot index a number 'count'"),
        ("1 / 0", "division by zero"),
        ("count // 0", "division by zero"),
        ("count % 0", "division by zero"),
        ("1 + 'a'", "unsupported operand types for '+': a number and a string"),
        ("true + 1", "unsupported operand types for '+': a boolean and a number"),
        ("'a' - 'b'", "unsupported operand types for '-'"),
        ("[1] + (2,)", "unsupported operand types for '+': a list and a list"),
        ("'a' * 2.0", "unsupported operand types for '*'"),
        ("'%d' % 5", "unsupported operand types for '%'"),
        ("-name", "unary '-' needs a number, not a string"),
        ("'a' < 1", "cannot compare a string and a number with '<'"),
        ("1 in count", "'in' needs a list, string or mapping on the right, not a number"),
        ("1 in name", "'in <string>' needs a string on the left, not a number"),
        ("[1] in target", "cannot look up a list in a mapping"),
        ("len(count)", "len() needs a list, string or mapping, not a number"),
        ("min(empty)", "min() of an empty list"),
        ("max(count)", "max() of one argument needs a list, not a number"),
        ("min(1, 'a')", "min() cannot compare these values"),
        ("abs('x')", "abs() needs a number, not a string"),
        ("round(name)", "round() needs a number, not a string"),
        ("round(1.5, 100000)", "round() digits must be an integer from -15 to 15"),
        ("round(1e308 * 10)", "cannot round inf"),
        ("any(count)", "any() needs a list, not a number"),
        ("distance([0], [1, 2])", "distance() first argument must be [x, y]"),
        ("distance([0, 0], {'x': 1})", "dict literals are not allowed"),
        ("distance([0, 0], target.tags)", "distance() second argument must be [x, y]"),
        ("distance([0, 0], [1, 2, 3])", "distance() between points of 2 and 3 coordinates"),
        ("'a' * 10000000", "result too long: more than 10000 characters (budget MAX_STRING_CHARS)"),
        ("[[0] * 10000] * 10000", "result too large"),
        ("[name * 5000] * 3", "result too long"),  # the text, before the list
        ("route * 100000", "result too large"),
        ("[0] * 99999999999999999999999999", "result too large"),
        # products of products: millions of digits, seconds per operation
        (" * ".join(["99999999999999999999"] * 10), "whole number too large in '*'"),
        ("count * 2 ** 3", "'**' is not allowed"),
        ("big * big // 3", "more than 128 bits (budget MAX_INT_BITS)"),
        ("huge // 7", "whole number too large in '//'"),
        ("huge % 7", "whole number too large in '%'"),
        ("huge - 1", "whole number too large in '-'"),
    ],
)
def test_runtime_faults_raise_expression_error(source: str, message: str) -> None:
    scope = {**SCOPE, "obj": Opaque(), "big": 2**100, "huge": 7**4000}
    start = time.process_time()
    with pytest.raises(ExpressionError) as info:
        parse_expression(source).evaluate(scope)
    assert time.process_time() - start < 0.5
    assert message in info.value.message
    assert "\n" not in info.value.message


def test_runtime_errors_carry_the_column_of_the_failing_node() -> None:
    with pytest.raises(ExpressionError) as info:
        parse_expression("battery > 0 and target.nope").evaluate(SCOPE)
    assert info.value.column == 17
    with pytest.raises(ExpressionError) as info:
        parse_expression("1 + len(count)").evaluate(SCOPE)
    assert info.value.column == 5


def test_opaque_objects_can_be_passed_and_compared_but_not_traversed() -> None:
    obj = Opaque()
    assert parse_expression("obj == obj").evaluate({"obj": obj}) is True
    assert parse_expression("[obj][0]").evaluate({"obj": obj}) is obj


def test_repetition_at_the_cap_is_allowed() -> None:
    assert len(value(f"'a' * {MAX_SEQUENCE_ITEMS}")) == MAX_SEQUENCE_ITEMS
    assert value(f"[0] * {MAX_SEQUENCE_ITEMS}") == [0] * MAX_SEQUENCE_ITEMS
    assert value("[] * 99999999999999999999999999") == []


def test_whole_numbers_up_to_the_cap_are_exact_and_beyond_it_refused() -> None:
    top = 2**MAX_INT_BITS - 1
    assert value(f"{2**64} * {2**63}") == 2**127
    assert value(f"{top} - 1 + 1") == top
    assert value(f"{top} // 3") == top // 3
    assert value(f"{2**127} * 4.0") == float(2**129)  # a float product is a float
    big = "9" * 300
    start = time.process_time()
    with pytest.raises(ExpressionError, match="budget MAX_INT_BITS"):
        value(f"{big} * {big} * {big}")
    with pytest.raises(ExpressionError, match="budget MAX_INT_BITS"):
        value(f"{top} + 1")
    assert time.process_time() - start < 0.5


# --------------------------------------------------------------------------- property

TOKENS = [
    "a", "b", "x.y", "s", "[", "]", "(", ")", ",", "+", "-", "*", "/", "//", "%", "**", "<", "==",
    " in ", " not ", " and ", " or ", "1", "0", "2.5", "'s'", '"t"', "len", "min", "max", "round",
    "distance", "abs", "any", "all", ".", "_", "__class__", "lambda", ":", "{", "}", " if ",
    " else ", " for ", " ", "true", "null", "10000", "99999999", "-1", "\\", "\n", "@", "~", " is ",
    ":=", "f'", "'", "é", "\x00",
]  # fmt: skip
FUZZ_SCOPE = {"a": [1, 2, "x", [3]], "b": {"x": 1, "y": {"z": 2}}, "x": {"y": 3.5}, "s": "abc"}


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(st.text(max_size=60), st.lists(st.sampled_from(TOKENS), max_size=30).map("".join)))
def test_random_text_parses_or_fails_cleanly_in_bounded_time(source: str) -> None:
    start = time.process_time()
    try:
        expr = parse_expression(source)
    except ExpressionError as error:
        assert error.message and "\n" not in error.message
    else:
        assert isinstance(expr, Expression)
        assert all(n.isidentifier() and n in source for n in expr.names)
        try:
            expr.evaluate(FUZZ_SCOPE)
        except ExpressionError as error:
            assert "\n" not in error.message
    assert time.process_time() - start < 0.5


# --------------------------------------------------------------------------- templates


def test_template_renders_holes() -> None:
    template = parse_template("could not photograph {target.id}")
    assert isinstance(template, Template)
    assert template.render(SCOPE) == "could not photograph obs-3"
    assert template.names == frozenset({"target"})
    assert template.parts[0] == "could not photograph "
    assert isinstance(template.parts[1], Expression)


def test_template_formats_values() -> None:
    template = parse_template(
        "{battery}% {distance(robot.pose, route[0])} m {1 / 3} {2.0} {count} {name} {nothing} "
        "{gas.alarm} {target.tags} {-0.0001}"
    )
    expected = "42.5% 2.508 m 0.333 2 7 eva None False ['pipe', 'valve'] 0"
    assert template.render(SCOPE) == expected
    assert template.names == frozenset(
        {"battery", "robot", "route", "count", "name", "nothing", "gas", "target"}
    )


def test_format_value() -> None:
    assert format_value(1.23456) == "1.235"
    assert format_value(1.5) == "1.5"
    assert format_value(-2.0) == "-2"
    assert format_value(math.inf) == "inf"
    assert format_value(True) == "True"
    assert format_value([1.5, 2]) == "[1.5, 2]"


def test_template_brace_escapes_and_braces_in_strings() -> None:
    assert parse_template("{{literal}} {name}").render(SCOPE) == "{literal} eva"
    assert parse_template("}}{{").render(SCOPE) == "}{"
    assert parse_template("{'}' + name + \"{\"}").render(SCOPE) == "}eva{"
    assert parse_template("{'it\\'s }'}").render(SCOPE) == "it's }"
    plain = parse_template("no holes here")
    assert plain.parts == ("no holes here",) and plain.names == frozenset()
    assert parse_template("").render(SCOPE) == ""


@pytest.mark.parametrize(
    ("source", "message", "column"),
    [
        ("bad } brace", "single '}' in template at column 5; write '}}' for a literal brace", 5),
        ("open { here", "unclosed '{' in template at column 6", 6),
        ("x {} y", "empty '{}' in template at column 3", 3),
        ("x { } y", "empty '{}' in template at column 3", 3),
        ("at {open('f')}", "function 'open' is not allowed", 5),
        ("ab {1 +} c", "syntax error at column", None),
        ("v {target.__class__}", "attribute '__class__' is not allowed", 4),
        ("{'x' * 10**9}", "operator '**' is not allowed", 8),
    ],
)
def test_template_parse_errors(source: str, message: str, column: int | None) -> None:
    with pytest.raises(ExpressionError) as info:
        parse_template(source)
    assert message in info.value.message
    if column is not None:
        assert info.value.column == column


def test_template_runtime_error_is_positioned_in_the_template() -> None:
    template = parse_template("target {target.id}, missing {target.nope}")
    with pytest.raises(ExpressionError) as info:
        template.render(SCOPE)
    assert info.value.message == "no field 'nope' in 'target'"
    assert info.value.column == 30


def test_template_length_is_bounded() -> None:
    with pytest.raises(ExpressionError, match="template too long"):
        parse_template("x" * 10_001)
