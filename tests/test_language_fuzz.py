"""Property-based fuzzing of the compiler: random YAML, random text and random mutations of
valid missions always end in a CompiledMission or a MissionError, quickly."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from eva_missions.language.compiler import CompiledMission, compile_mission
from eva_missions.language.errors import MissionError

VALID = """mission: fuzz
params:
  route: {type: route, default: [[1.0, -2.3], [2.75, -0.8]]}
  r: {type: float, default: 1.0, min: 0.3}
guards:
  - {when: "battery < 0.2", do: {return_to_dock: {}}}
subtrees:
  snap:
    params: {target: {type: obstacle}}
    root:
      fallback:
        - navigate: {goal: [1, 2], tolerance: $r}
        - log: "no photo of {target.id}"
root:
  sequence:
    - detect_obstacles: {action: start}
    - follow_route: {waypoints: $route}
      on_failure: {retry: 1, then: skip}
    - detect_obstacles: {action: stop, output: obstacles}
    - for_each: {items: $obstacles, as: o, do: {use: snap, with: {target: $o}}}
    - state_machine:
        initial: a
        states:
          a: {do: {check: "len(obstacles) >= 0"}, on: {success: b, failure: abort}}
          b: {do: {timeout: {seconds: 5, do: {wait: 1}}}, on: {success: done}}
"""
WORDS = [
    "sequence",
    "fallback",
    "state_machine",
    "for_each",
    "use",
    "include",
    "check",
    "navigate",
    "$route",
    "$o",
    "{",
    "}",
    "[",
    "]",
    ":",
    "-",
    "&a",
    "*a",
    "!!str",
    "\t",
    "__class__",
    "retry",
    "on",
    "do",
    "initial",
    "states",
    "\n",
    "  ",
    "'",
    '"',
]
SETTINGS = settings(
    max_examples=100, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck)
)
_DIR = Path(tempfile.mkdtemp(prefix="eva-fuzz-"))


def _check(text: str | bytes) -> None:
    path = _DIR / "m.yaml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8", "surrogatepass"))
    start = time.process_time()
    try:
        result = compile_mission(path)
        assert isinstance(result, CompiledMission)
    except MissionError as exc:
        assert exc.diagnostics and all("\n" not in d.message for d in exc.diagnostics)
    assert time.process_time() - start < 2.0


def test_the_seed_mission_is_valid() -> None:
    path = _DIR / "seed.yaml"
    path.write_text(VALID)
    compile_mission(path)


@SETTINGS
@given(st.binary(max_size=300))
def test_random_bytes(data: bytes) -> None:
    _check(data)


scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-10, 10),
    st.floats(-5, 5),
    st.sampled_from(WORDS),
    st.text(max_size=8),
)
documents = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.dictionaries(st.sampled_from(WORDS + ["mission", "root"]), inner, max_size=4),
    ),
    max_leaves=30,
)


@SETTINGS
@given(documents)
def test_random_yaml_documents(doc: Any) -> None:
    _check(yaml.safe_dump(doc))


@SETTINGS
@given(
    st.lists(
        st.tuples(st.integers(0, len(VALID)), st.integers(0, 6), st.sampled_from(WORDS)),
        min_size=1,
        max_size=5,
    )
)
def test_random_text_mutations_of_a_valid_mission(edits: list[tuple[int, int, str]]) -> None:
    text = VALID
    for position, cut, insert in edits:
        text = text[:position] + insert + text[position + cut :]
    _check(text)


def _paths(value: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix]
    if isinstance(value, dict):
        for key, item in value.items():
            out += _paths(item, (*prefix, key))
    elif isinstance(value, list):
        for index, item in enumerate(value):
            out += _paths(item, (*prefix, index))
    return out


@SETTINGS
@given(st.data())
def test_random_structural_mutations_of_a_valid_mission(data: st.DataObject) -> None:
    doc = yaml.safe_load(VALID)
    paths = _paths(doc)[1:]
    for _ in range(data.draw(st.integers(1, 3))):
        path = data.draw(st.sampled_from(paths))
        parent = doc
        try:
            for step in path[:-1]:
                parent = parent[step]
            parent[path[-1]] = data.draw(documents)
        except (KeyError, IndexError, TypeError):
            continue
    _check(yaml.safe_dump(doc))
