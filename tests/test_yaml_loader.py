"""The mission YAML loader: plain data with positions, and a clear diagnostic for every abuse."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from eva_missions.language import yaml_loader
from eva_missions.language.errors import Diagnostic, MissionError
from eva_missions.language.yaml_loader import (
    MapNode,
    Node,
    ScalarNode,
    SeqNode,
    load_yaml,
    load_yaml_text,
)

MISSION = """\
# inspection round
mission: inspection
version: 1
params:
  speed: 0.25
  retries: 3
  dry_run: false
  note: ~
  on: yes
  date: 2024-06-01
  hex: 0x1F
tree:
  sequence:
    - navigate: {x: 1.0, y: -2.3}
    - check: "battery > 20"
    - photograph:
        target: obstacle
        on_failure: 'could not photograph {target.id}'
"""


def diagnostic_of(text: str) -> Diagnostic:
    """The single diagnostic that loading ``text`` must raise."""
    with pytest.raises(MissionError) as info:
        load_yaml_text(text, "m.yaml")
    assert len(info.value.diagnostics) == 1
    return info.value.diagnostics[0]


# --------------------------------------------------------------------------- valid documents


def test_mission_document_round_trips_to_plain_data() -> None:
    root = load_yaml_text(MISSION, "m.yaml")
    assert root.to_python() == {
        "mission": "inspection",
        "version": 1,
        "params": {
            "speed": 0.25,
            "retries": 3,
            "dry_run": False,
            "note": None,
            "on": True,  # key kept as written, value typed as YAML 1.1 does
            "date": "2024-06-01",  # timestamps stay strings
            "hex": 31,
        },
        "tree": {
            "sequence": [
                {"navigate": {"x": 1.0, "y": -2.3}},
                {"check": "battery > 20"},
                {
                    "photograph": {
                        "target": "obstacle",
                        "on_failure": "could not photograph {target.id}",
                    }
                },
            ]
        },
    }


def test_every_node_knows_its_line_and_column() -> None:
    root = load_yaml_text(MISSION, "m.yaml")
    assert isinstance(root, MapNode)
    assert (root.file, root.line, root.col) == ("m.yaml", 2, 1)
    assert root.keys() == ["mission", "version", "params", "tree"]
    version = root.key_node("version")
    assert version is not None and (version.line, version.col) == (3, 1)
    params = root.get("params")
    assert isinstance(params, MapNode) and (params.line, params.col) == (5, 3)
    speed = params.get("speed")
    assert isinstance(speed, ScalarNode) and (speed.line, speed.col, speed.value) == (5, 10, 0.25)
    sequence = root.get("tree").get("sequence")  # type: ignore[union-attr]
    assert isinstance(sequence, SeqNode) and len(sequence) == 3
    nav = sequence[0].get("navigate")  # type: ignore[attr-defined]
    assert isinstance(nav, MapNode) and (nav.line, nav.col) == (14, 17)
    y = nav.get("y")
    assert isinstance(y, ScalarNode) and (y.line, y.col, y.value) == (14, 29, -2.3)
    check = sequence[1].get("check")  # type: ignore[attr-defined]
    assert isinstance(check, ScalarNode)
    assert (check.line, check.col, check.plain, check.text) == (15, 14, False, "battery > 20")
    on_failure = sequence[2].get("photograph").get("on_failure")  # type: ignore[attr-defined]
    assert (on_failure.line, on_failure.col) == (18, 21)
    assert on_failure.diagnostic("bad").__str__() == "m.yaml:18:21: bad"


def test_scalars_are_typed_like_yaml_1_1_safe_loading() -> None:
    text = "a: 1_000\nb: 1.5e+3\nc: .inf\nd: 'yes'\ne: No\nf: 1e3\ng: ''\nh:\ni: 0o17\nj: 017\n"
    data = load_yaml_text(text, "m.yaml").to_python()
    assert data == {
        "a": 1000,
        "b": 1500.0,
        "c": float("inf"),
        "d": "yes",
        "e": False,
        "f": "1e3",  # YAML 1.1: no dot, so not a float
        "g": "",
        "h": None,
        "i": "0o17",  # YAML 1.1 octal is 017, not 0o17
        "j": 15,
    }


def test_scalar_keys_are_strings_as_written() -> None:
    data = load_yaml_text("1: x\non: y\nnull: z\n2.5: w\n'q': v\n", "m.yaml").to_python()
    assert data == {"1": "x", "on": "y", "null": "z", "2.5": "w", "q": "v"}


def test_aliases_share_the_anchored_node_and_expand_in_plain_data() -> None:
    root = load_yaml_text("route: &r [[0, 0], [1, 2]]\nagain: *r\n", "m.yaml")
    assert isinstance(root, MapNode)
    assert root.get("route") is root.get("again")
    assert root.to_python() == {"route": [[0, 0], [1, 2]], "again": [[0, 0], [1, 2]]}


def test_explicit_document_markers_and_bom_are_accepted() -> None:
    root = load_yaml_text("\ufeff---\na: 1\n...\n", "m.yaml")
    assert root.to_python() == {"a": 1}
    assert (root.line, root.col) == (2, 1)


def test_quoted_merge_key_is_an_ordinary_key() -> None:
    assert load_yaml_text("'<<': 1\n", "m.yaml").to_python() == {"<<": 1}


def test_scalar_document_and_node_api() -> None:
    root = load_yaml_text("[a, {k: v}]", "m.yaml")
    assert isinstance(root, SeqNode) and root.kind == "sequence"
    items = list(root)
    assert items[0].kind == "scalar" and items[1].kind == "mapping"
    mapping = items[1]
    assert isinstance(mapping, MapNode)
    assert "k" in mapping and "x" not in mapping and mapping.get("x") is None
    assert [(k, v.to_python()) for k, v in mapping.items()] == [("k", "v")]
    error = mapping.error("boom")
    assert isinstance(error, MissionError) and str(error) == "m.yaml:1:5: boom"


# --------------------------------------------------------------------------- rejected documents


@pytest.mark.parametrize(
    ("text", "line", "col", "message"),
    [
        # syntax
        ("a: [1, 2\n", 2, 1, "YAML syntax error: expected ',' or ']'"),
        ("a: b: c\n", 1, 5, "YAML syntax error: mapping values are not allowed here: a ': '"),
        ("a: 'open\n", 1, 4, "YAML syntax error: unclosed quote: this string never ends"),
        ('a:\n  b: "x\n  c: 1\n', 2, 6, "YAML syntax error: unclosed quote"),  # at the quote
        ("a:\n  - 1\n - 2\n", 3, 2, "but found '<block sequence start>': this line does not"),
        ("- a\nb: 1\n", 2, 1, "YAML syntax error:"),
        # tabs
        ("a:\n\tb: 1\n", 2, 1, "tab character in indentation; use spaces"),
        ("a:\n  - 1\n \t- 2\n", 3, 2, "tab character in indentation; use spaces"),
        ("a:\t1\n", 1, 3, "tab character not allowed here; use spaces"),
        # duplicate keys
        ("a: 1\nb: 2\na: 3\n", 3, 1, "duplicate key 'a' (first at line 1)"),
        ("x:\n  k: 1\n  k: 2\n", 3, 3, "duplicate key 'k' (first at line 2)"),
        ("{a: 1, a: 2}\n", 1, 8, "duplicate key 'a' (first at line 1)"),
        ("1: a\n'1': b\n", 2, 1, "duplicate key '1' (first at line 1)"),
        # tags
        ("x: !!python/object:os.system ls\n", 1, 4, "tags are not allowed"),
        ("x: !!python/object/apply:os.system [ls]\n", 1, 4, "tags are not allowed"),
        ("x: !foo bar\n", 1, 4, "tags are not allowed (found '!foo')"),
        ("x: !!str 1\n", 1, 4, "tags are not allowed (found '!!str')"),
        ("x: ! 1\n", 1, 4, "tags are not allowed (found '!')"),
        ("x: !!map {a: 1}\n", 1, 4, "tags are not allowed (found '!!map')"),
        ("x: !!binary aGVsbG8=\n", 1, 4, "tags are not allowed"),
        # aliases and anchors
        ("a: &x [*x]\n", 1, 8, "recursive alias '*x'"),
        ("a: *nowhere\n", 1, 4, "undefined alias '*nowhere'"),
        ("a: &x 1\nb: &x 2\n", 2, 4, "duplicate anchor '&x' (first at line 1)"),
        ("a: &k key\n*k : 1\n", 2, 1, "aliases cannot be used as mapping keys"),
        ("<<: {a: 1}\n", 1, 1, "merge keys '<<' are not supported"),
        ("base: &b {a: 1}\nx:\n  <<: *b\n", 3, 3, "merge keys '<<' are not supported"),
        # documents
        ("a: 1\n---\nb: 2\n", 2, 1, "only one YAML document allowed"),
        ("--- 1\n--- 2\n", 2, 1, "only one YAML document allowed"),
        ("", 1, 1, "empty mission file"),
        ("   \n\n  \n", 1, 1, "empty mission file"),
        ("# only a comment\n", 1, 1, "empty mission file"),
        # keys
        ("? [a, b]\n: x\n", 1, 3, "mapping keys must be scalars, not a sequence"),
        ("{[a]: 1}\n", 1, 2, "mapping keys must be scalars, not a sequence"),
        ("? {a: 1}\n: x\n", 1, 3, "mapping keys must be scalars, not a mapping"),
        # characters and sizes
        ("a: \x07\n", 1, 4, "not a text file (control character U+0007)"),
        ("a: 1\nb: x\x00y\n", 2, 5, "not a text file (contains NUL bytes)"),
        ("a: " + "1" * 65 + "\n", 1, 4, "number too long"),
        ("a: " + "1:" * 40 + "1\n", 1, 4, "number too long"),
    ],
)
def test_rejected_with_position(text: str, line: int, col: int, message: str) -> None:
    diagnostic = diagnostic_of(text)
    assert message in diagnostic.message
    assert (diagnostic.file, diagnostic.line, diagnostic.col) == ("m.yaml", line, col)
    assert "\n" not in diagnostic.message


def test_too_large_text() -> None:
    text = "a: '" + "x" * yaml_loader.MAX_FILE_BYTES + "'\n"
    assert diagnostic_of(text).message.startswith("file too large")


def test_node_count_is_bounded_without_aliases(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(yaml_loader, "MAX_NODES", 50)
    assert load_yaml_text("[" + ", ".join(["1"] * 49) + "]", "m.yaml").to_python() == [1] * 49
    diagnostic = diagnostic_of("[" + ", ".join(["1"] * 60) + "]")
    assert diagnostic.message == "document too large: more than 50 nodes (budget MAX_NODES)"
    assert (diagnostic.line, diagnostic.col) == (1, 2 + 3 * 49)  # the 51st node


# --------------------------------------------------------------------------- bombs


@pytest.mark.parametrize(
    ("text", "line", "col"),
    [
        ("[" * 10_000 + "]" * 10_000, 1, 201),
        ("{a: " * 10_000 + "1" + "}" * 10_000, 1, 801),
        ("- " * 10_000 + "x\n", 1, 401),
        ("".join("  " * i + "k:\n" for i in range(250)), 201, 401),
    ],
)
def test_deep_nesting_is_rejected_quickly(text: str, line: int, col: int) -> None:
    start = time.process_time()
    diagnostic = diagnostic_of(text)
    assert time.process_time() - start < 1.0
    assert diagnostic.message == "nesting too deep: more than 200 levels (budget MAX_DEPTH)"
    assert (diagnostic.line, diagnostic.col) == (line, col)


def test_nesting_at_the_limit_is_accepted() -> None:
    depth = yaml_loader.MAX_DEPTH
    assert load_yaml_text("[" * depth + "]" * depth, "m.yaml").to_python() is not None
    assert diagnostic_of("[" * (depth + 1) + "]" * (depth + 1)).message.startswith("nesting")


def test_nesting_through_an_alias_is_bounded() -> None:
    deep = "[" * 150 + "1" + "]" * 150
    text = f"a: &deep {deep}\nb: {'[' * 60}*deep{']' * 60}\n"
    diagnostic = diagnostic_of(text)
    assert diagnostic.message == "nesting too deep after alias expansion (budget MAX_DEPTH)"
    assert (diagnostic.line, diagnostic.col) == (2, 64)


def billion_laughs() -> str:
    lines = ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for level in range(1, 9):
        name, prev = chr(ord("a") + level), chr(ord("a") + level - 1)
        lines.append(f"{name}: &{name} [" + ", ".join([f"*{prev}"] * 9) + "]")
    return "\n".join(lines) + "\n"


def test_billion_laughs_is_rejected_quickly() -> None:
    start = time.process_time()
    diagnostic = diagnostic_of(billion_laughs())
    assert time.process_time() - start < 1.0
    assert diagnostic.message == "document too large after alias expansion (budget MAX_NODES)"
    # a..e expand to about 75 000 nodes; the second '*e' in line f crosses 100 000.
    assert diagnostic.line == 6


def test_moderate_alias_reuse_is_fine() -> None:
    text = "p: &p [1, 2]\nroute: [*p, *p, *p, *p]\n"
    assert load_yaml_text(text, "m.yaml").to_python()["route"] == [[1, 2]] * 4


# --------------------------------------------------------------------------- files


def test_load_yaml_reads_a_file(tmp_path: Path) -> None:
    path = tmp_path / "mission.yaml"
    path.write_text(MISSION, encoding="utf-8")
    root = load_yaml(path)
    assert root.file == str(path)
    assert root.to_python()["tree"]["sequence"][1] == {"check": "battery > 20"}


def file_diagnostic(path: Path) -> Diagnostic:
    with pytest.raises(MissionError) as info:
        load_yaml(path)
    return info.value.diagnostics[0]


def test_missing_and_unreadable_files_are_named(tmp_path: Path) -> None:
    missing = tmp_path / "nope.yaml"
    diagnostic = file_diagnostic(missing)
    assert diagnostic.file == str(missing)
    assert f"cannot read mission file '{missing}'" in diagnostic.message
    assert "No such file" in diagnostic.message
    folder = file_diagnostic(tmp_path)
    assert f"cannot read mission file '{tmp_path}': a folder, not a file" == folder.message


def test_binary_garbage_is_not_a_text_file(tmp_path: Path) -> None:
    path = tmp_path / "garbage.yaml"
    path.write_bytes(np.random.default_rng(7).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    assert file_diagnostic(path).message.startswith("not a text file")


def test_invalid_utf8_is_pinned_to_its_byte(tmp_path: Path) -> None:
    path = tmp_path / "latin1.yaml"
    path.write_bytes("a: 1\nname: caf\u00e9\n".encode("latin-1"))
    diagnostic = file_diagnostic(path)
    assert diagnostic.message == "not a text file (invalid UTF-8)"
    assert (diagnostic.line, diagnostic.col) == (2, 10)


def test_utf16_file_is_not_a_text_file(tmp_path: Path) -> None:
    path = tmp_path / "utf16.yaml"
    path.write_bytes("a: 1\n".encode("utf-16"))
    assert file_diagnostic(path).message.startswith("not a text file")


def test_empty_and_huge_files(tmp_path: Path) -> None:
    empty = tmp_path / "empty.yaml"
    empty.write_bytes(b"")
    assert file_diagnostic(empty).message == "empty mission file"
    huge = tmp_path / "huge.yaml"
    huge.write_bytes(b"# " + b"x" * yaml_loader.MAX_FILE_BYTES + b"\na: 1\n")
    diagnostic = file_diagnostic(huge)
    assert diagnostic.message.startswith("file too large")
    assert (diagnostic.line, diagnostic.col) == (1, 1)


def test_utf8_columns_count_characters(tmp_path: Path) -> None:
    path = tmp_path / "utf8.yaml"
    path.write_text("name: café\ncafé: 1\ncafé: 2\n", encoding="utf-8-sig")
    diagnostic = file_diagnostic(path)
    assert (diagnostic.line, diagnostic.col) == (3, 1)
    assert diagnostic.message == "duplicate key 'café' (first at line 2)"


# --------------------------------------------------------------------------- errors module


def test_diagnostics_format_and_mission_error_joins_them() -> None:
    first = Diagnostic("a.yaml", 3, 7, "bad thing")
    second = Diagnostic("a.yaml", 9, 1, "worse thing")
    assert str(first) == "a.yaml:3:7: bad thing"
    error = MissionError([first, second])
    assert error.diagnostics == [first, second]
    assert str(error) == "a.yaml:3:7: bad thing\na.yaml:9:1: worse thing"
    assert str(MissionError.at("b.yaml", 1, 2, "x")) == "b.yaml:1:2: x"
    with pytest.raises(ValueError):
        MissionError([])


# --------------------------------------------------------------------------- property

YAML_PIECES = [
    "a", "b", ":", " ", "  ", "\n", "- ", "[", "]", "{", "}", ",", "&x ", "*x", "!!str ", "!t ",
    "? ", "'", '"', "#", "---\n", "...\n", "\t", "|\n", ">\n", "1", "<<", "~", "\u00e9",
    "%YAML 1.1\n",
]  # fmt: skip


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.one_of(
        st.text(max_size=80),
        st.lists(st.sampled_from(YAML_PIECES), max_size=40).map("".join),
    )
)
def test_any_text_gives_a_tree_or_a_positioned_mission_error(text: str) -> None:
    try:
        node = load_yaml_text(text, "fuzz.yaml")
    except MissionError as error:
        for diagnostic in error.diagnostics:
            assert diagnostic.file == "fuzz.yaml"
            assert diagnostic.line >= 1 and diagnostic.col >= 1
            assert diagnostic.message and "\n" not in diagnostic.message
        return
    assert isinstance(node, Node)
    node.to_python()


def test_the_slow_parser_reads_a_bounded_amount_per_mission(tmp_path: Path) -> None:
    """A tab sends a file to PyYAML's pure-Python parser, ten times slower than libyaml's:
    13 included libraries of 140 KB with a tab each took 41 s to validate. The careful
    parser now reads at most MAX_SLOW_PARSE_CHARS per mission, includes counted."""
    from eva_missions.language.compiler import compile_mission

    params = "\n".join(f"  p{i}: {{type: list, default: [1, 2, 3, 4]}}" for i in range(2500))
    for k in range(13):
        (tmp_path / f"lib{k}.yaml").write_text(
            f'mission: "lib\t{k}"\nparams:\n{params}\nsubtrees:\n'
            f"  s{k}:\n    root: {{succeed: {{}}}}\n"
        )
    includes = "".join(f"    - include: lib{k}.yaml\n" for k in range(13))
    (tmp_path / "main.yaml").write_text(f"mission: main\nroot:\n  sequence:\n{includes}")
    started = time.process_time()
    with pytest.raises(MissionError) as info:
        compile_mission(tmp_path / "main.yaml", {})
    assert time.process_time() - started < 8.0
    assert "budget MAX_SLOW_PARSE_CHARS" in str(info.value)
    assert "lib12.yaml:1:14: a tab here" in str(info.value)  # at the tab
    # a small file with a tab still goes through the careful parser, and loads
    (tmp_path / "small.yaml").write_text('mission: "a\tb"\nroot: {succeed: {}}\n')
    assert compile_mission(tmp_path / "small.yaml", {}).mission.name == "a\tb"
