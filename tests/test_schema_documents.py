"""The JSON Schema editors use (``eva schema``) against the project's own documents.

Every shipped mission, every mission example in the README and docs/*.md and every valid
corpus file must pass; the broken corpus files whose fault the schema can see must fail
(each listed with what the schema catches). The other broken files are listed too, with
why the schema cannot see their fault (it is then the compiler's: names, expressions,
states, included files, budgets), so that every corpus file is accounted for. Documents
are read with the language's own YAML loader (``on:`` is the key ``on``, as in the
editor's YAML 1.2, not PyYAML's ``True``).
"""

from __future__ import annotations

import json
import re
import textwrap
from pathlib import Path
from typing import Any

import jsonschema
import pytest
import yaml
from jsonschema.validators import validator_for

from eva_missions import cli
from eva_missions.language.compiler import (
    MISSION_KEYS,
    MODIFIERS,
    SUBTREE_KEYS,
    compile_document,
    compile_mission,
)
from eva_missions.language.errors import MissionError
from eva_missions.language.params import PARAM_KEYS
from eva_missions.language.schema import LANGUAGE_NODES, mission_schema, registered
from eva_missions.language.yaml_loader import load_yaml, load_yaml_text
from eva_missions.manifest import REQUIRED, Arg, Manifest
from eva_missions.registry import Registry, default_registry

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "missions"
CORPUS = ROOT / "tests" / "corpus"
SCHEMA = mission_schema()
VALIDATOR = jsonschema.Draft202012Validator(SCHEMA)
NODE_VALIDATOR = jsonschema.Draft202012Validator(  # one node, as the mission's nodes are
    {key: SCHEMA[key] for key in ("$schema", "$defs")} | {"$ref": "#/$defs/node"}
)


def problems(document: Any, validator: jsonschema.Draft202012Validator = VALIDATOR) -> list[str]:
    """The schema's complaints about ``document``, as ``path: message`` lines."""
    return [
        f"{'/'.join(map(str, e.absolute_path)) or '(top)'}: {e.message[:200]}"
        for e in validator.iter_errors(document)
    ]


def _rel(path: Path) -> str:
    return path.relative_to(ROOT).as_posix()


# --------------------------------------------------------------------------- missions/

# Deliberately wrong (tests/test_writer_examples.py checks the compiler's messages).
MISTAKES = MISSIONS / "examples" / "mistakes" / "mistakes.yaml"
SHIPPED = sorted(p for p in MISSIONS.rglob("*.yaml") if p != MISTAKES)


def test_shipped_missions_are_found() -> None:
    names = {_rel(p) for p in SHIPPED}
    assert {"missions/patrol.yaml", "missions/examples/lib/inspect.yaml"} <= names


@pytest.mark.parametrize("path", SHIPPED, ids=_rel)
def test_shipped_mission_passes(path: Path) -> None:
    assert problems(load_yaml(path).to_python()) == []


def test_the_mistakes_example_is_rejected() -> None:
    found = problems(load_yaml(MISTAKES).to_python())
    assert any("'navigat' was unexpected" in p for p in found), found  # misspelt node
    assert any(p.startswith("root/sequence/4/wait") for p in found), found  # wait: -1


# --------------------------------------------------------------------------- docs


def _doc_blocks() -> list[tuple[str, str]]:
    """(``FILE:LINE``, text) of every ```yaml block in the README and docs/*.md."""
    blocks = []
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        text = path.read_text()
        for match in re.finditer(r"^[ \t]*```ya?ml[^\n]*\n(.*?)^[ \t]*```", text, re.M | re.S):
            line = text.count("\n", 0, match.start()) + 1
            blocks.append((f"{_rel(path)}:{line}", textwrap.dedent(match.group(1))))
    return blocks


NODE_KEYS = set(SCHEMA["$defs"]["node"]["properties"]) - set(MODIFIERS)


def _classify(data: Any) -> str:
    """What a block shows: ``mission`` (a mapping with a mission's ``mission``, ``root`` or
    ``subtrees`` key), ``node`` (a mapping with a node type or skill key), ``nodes`` (a
    list of those), or ``other`` (a schedule, settings...)."""
    if isinstance(data, dict) and {"mission", "root", "subtrees"} & set(data):
        return "mission"
    if isinstance(data, dict) and "map" in data:  # a world file (docs/worlds.md)
        return "world"
    if isinstance(data, dict) and NODE_KEYS & set(data):
        return "node"
    if isinstance(data, list) and data and all(_classify(item) == "node" for item in data):
        return "nodes"
    return "other"


DOC_BLOCKS = [(where, load_yaml_text(text, where).to_python()) for where, text in _doc_blocks()]
DOC_MISSIONS = [(w, d) for w, d in DOC_BLOCKS if _classify(d) not in ("other", "world")]
DOC_WORLDS = [(w, d) for w, d in DOC_BLOCKS if _classify(d) == "world"]


def test_doc_examples_are_found() -> None:
    kinds = [_classify(d) for _, d in DOC_MISSIONS]
    places = {w.split(":")[0] for w, _ in DOC_MISSIONS}
    assert kinds.count("mission") >= 3 and "nodes" in kinds
    assert {"README.md", "docs/missions.md"} <= places
    # a block left out is no part of a mission (no mission-file key at its top)
    others = [d for _, d in DOC_BLOCKS if _classify(d) == "other"]
    assert others and not any(isinstance(d, dict) and set(d) & set(MISSION_KEYS) for d in others)


@pytest.mark.parametrize(("where", "data"), DOC_MISSIONS, ids=[w for w, _ in DOC_MISSIONS])
def test_doc_example_passes(where: str, data: Any) -> None:
    kind = _classify(data)
    if kind != "mission":  # a fragment: one node or a list of nodes
        nodes = data if kind == "nodes" else [data]
        assert [p for node in nodes for p in problems(node, NODE_VALIDATOR)] == []
        return
    # A fragment showing part of a mission (``root:`` only) gets the name it leaves out.
    document = data if "mission" in data else {"mission": "doc_example", **data}
    assert problems(document) == []


@pytest.mark.parametrize(("where", "data"), DOC_WORLDS, ids=[w for w, _ in DOC_WORLDS])
def test_doc_world_example_loads(where: str, data: Any, tmp_path: Path) -> None:
    """A world example, as ``worlds/<name>/world.yaml`` beside the shipped worlds."""
    from sim_backend.world import load_world

    (tmp_path / "worlds" / "example").mkdir(parents=True)
    (tmp_path / "worlds" / "vg12").symlink_to(ROOT / "worlds" / "vg12")
    path = tmp_path / "worlds" / "example" / "world.yaml"
    path.write_text(yaml.safe_dump(data))
    load_world(path)


def test_doc_world_examples_are_found() -> None:
    assert {w.split(":")[0] for w, _ in DOC_WORLDS} >= {"docs/worlds.md"}


# --------------------------------------------------------------------------- tests/corpus

# Valid corpus files: the hostile cases `eva run` starts (their attack is at run time;
# param_bomb's is its --param). Each is also compiled below, so "valid" is checked.
CASES = yaml.safe_load((CORPUS / "hostile" / "cases.yaml").read_text())
VALID = sorted(f"hostile/{c['file']}" for c in CASES.values() if c["mode"] == "run")

# Broken files whose fault the schema sees: each must be rejected.
REJECTED = {
    "bad/bad_enum.yaml": "on_unreachable: cry is not one of the argument's choices",
    "bad/bad_ref_syntax.yaml": "$1abc is not a well-formed reference",
    "bad/bad_route.yaml": "a waypoint [1] has fewer than 2 coordinates",
    "bad/empty_sequence.yaml": "a sequence needs at least one child",
    "bad/for_each_bad_as.yaml": "for_each as: 3 is not a variable name",
    "bad/guard_missing_do.yaml": "a guard without do",
    "bad/missing_argument.yaml": "navigate without its required goal",
    "bad/missing_mission.yaml": "no mission key",
    "bad/missing_root.yaml": "neither root nor subtrees (a library)",
    "bad/node_not_mapping.yaml": "a node written as a bare string",
    "bad/not_a_mapping.yaml": "the document is a list, not a mapping",
    "bad/on_failure_bad.yaml": "on_failure then: pray is not skip, abort or ask_operator",
    "bad/out_of_range.yaml": "tolerance 9 is above the argument's maximum",
    "bad/parallel_bad_policy.yaml": "policy: most is not all, one or {n: N}",
    "bad/param_bad_type.yaml": "parameter type widget is not a type",
    "bad/retry_negative.yaml": "retry times -2 is below 0",
    "bad/sm_missing_do.yaml": "a state without do",
    "bad/sm_missing_initial.yaml": "a state machine without initial",
    "bad/teleop_not_bool.yaml": "teleop_override: maybe is not a boolean",
    "bad/template_unclosed.yaml": "a log template with an unclosed {",
    "bad/two_type_keys.yaml": "a node with two type keys",
    "bad/unknown_argument.yaml": "navigate has no argument speed",
    "bad/unknown_node.yaml": "fly_to is no node type or skill",
    "bad/unknown_top_key.yaml": "weather is no top-level key",
    "bad/wait_negative.yaml": "wait -1 is below 0",
    "bad/with_without_use.yaml": "with beside a node other than use / include",
    "bad/wrong_type.yaml": "tolerance: wide is not a number",
    "hostile/validate/diagnostics_flood.yaml": "3000 unknown node types",
    "hostile/validate/lib/silence_guard.yaml": "set writes the reserved name comms_age",
    "hostile/validate/reserved_names.yaml": "a parameter, a set, a for_each and an output "
    "named after reserved names",
    "hostile/validate/shared_checks.yaml": "not_a_node is no node type",
    "hostile/validate/terminal_escape.yaml": "a node type made of escape sequences",
}

# Broken files the YAML loader refuses before there is a document to check.
REFUSED_BY_LOADER = {
    "bad/alias_bomb.yaml",
    "bad/binary_garbage.yaml",
    "bad/deep_nesting.yaml",
    "bad/duplicate_keys.yaml",
    "bad/empty.yaml",
    "bad/merge_key.yaml",
    "bad/tabs.yaml",
    "bad/tag.yaml",
    "bad/two_documents.yaml",
    "bad/yaml_syntax.yaml",
}

# Broken files whose fault the schema cannot see: it must accept them (they are
# well-formed; the compiler rejects them).
BEYOND_THE_SCHEMA = {
    **{
        f"bad/{name}.yaml": "the expression itself"
        for name in (
            "expr_call",
            "expr_dunder",
            "expr_eval",
            "expr_lambda",
            "expr_syntax",
            "expr_unknown_name",
            "guard_bad_expr",
        )
    },
    "bad/include_cycle.yaml": "what the included file holds",
    "bad/include_missing.yaml": "whether the included file exists",
    "bad/param_default_range.yaml": "a default against its own min",
    "bad/sm_bad_initial.yaml": "initial against the names of the states",
    "bad/sm_unknown_outcome.yaml": "which outcomes the state's node sets",
    "bad/sm_unknown_state.yaml": "on targets against the names of the states",
    "bad/sm_unreachable.yaml": "reachability of states",
    "bad/subtree_bad_with.yaml": "with values against the subtree's parameter types",
    "bad/subtree_cycle.yaml": "subtrees using each other",
    "bad/timeout_ref.yaml": "whether $later is a parameter (it is a variable)",
    "bad/undefined_ref.yaml": "whether $nowhere is defined",
    "bad/unknown_subtree.yaml": "use against the names of the subtrees",
    **{
        f"hostile/include_fanout/inc{i:02d}.yaml": "the include expansions budget"
        for i in range(16)
    },
    "hostile/validate/include_absolute.yaml": "where an included file is",
    "hostile/validate/include_dotdot.yaml": "where an included file is",
    "hostile/validate/include_missing_outside.yaml": "where an included file is",
    "hostile/validate/include_proc.yaml": "where an included file is",
    "hostile/validate/include_reserved.yaml": "what the included file does",
    "hostile/validate/node_flood.yaml": "the node budget",
    "hostile/validate/param_share.yaml": "the value budgets",
    "hostile/validate/subtree_fanout.yaml": "the subtree expansions budget",
    "hostile/validate/value_bytes.yaml": "the value budgets",
}


def _corpus(name: str) -> Any:
    return load_yaml(CORPUS / name).to_python()


def test_every_corpus_file_is_accounted_for() -> None:
    files = {p.relative_to(CORPUS).as_posix() for p in CORPUS.rglob("*.yaml")}
    files -= {"expected.yaml", "hostile/cases.yaml"}
    groups = [set(VALID), set(REJECTED), REFUSED_BY_LOADER, set(BEYOND_THE_SCHEMA)]
    assert sum(len(g) for g in groups) == len(set().union(*groups)), "a file in two lists"
    assert set().union(*groups) == files
    assert len(VALID) >= 10 and len(REJECTED) >= 25


@pytest.mark.parametrize("name", VALID)
def test_valid_corpus_file_compiles_and_passes(name: str) -> None:
    compile_mission(CORPUS / name)
    assert problems(_corpus(name)) == []


@pytest.mark.parametrize("name", sorted(REJECTED))
def test_broken_corpus_file_is_rejected(name: str) -> None:
    assert problems(_corpus(name)), f"{name}: the schema should catch: {REJECTED[name]}"


@pytest.mark.parametrize("name", sorted(REFUSED_BY_LOADER))
def test_loader_refuses(name: str) -> None:
    with pytest.raises(MissionError):
        load_yaml(CORPUS / name)


@pytest.mark.parametrize("name", sorted(BEYOND_THE_SCHEMA))
def test_fault_beyond_the_schema_is_accepted(name: str) -> None:
    assert problems(_corpus(name)) == [], BEYOND_THE_SCHEMA[name]


# --------------------------------------------------------------------------- schema vs compiler

_PARAMS = """\
params:
  n: {type: int, default: 2}
  laps: {type: int, default: -1, min: -1}
  s: {type: float, default: 1.5}
  spot: {type: pose, default: [1.0, -1.0]}
  obj: {x: 1.0, y: -0.5, id: a}
  items: [1, 2]
  until: success
  then: skip
  why: tired
"""

# (mission body after the params, what the compiler and the schema both say)
AGREEMENT = [
    # parameters and references where the language takes them
    ("root: {repeat: {times: $laps, do: {succeed: {}}}}", True),
    ("root: {retry: {times: $n, do: {succeed: {}}}}", True),
    ("root: {timeout: {seconds: $s, do: {succeed: {}}}}", True),
    ("root: {delay: {seconds: $s, do: {succeed: {}}}}", True),
    ("root: {rate: {period: $s, do: {succeed: {}}}}", True),
    ("root: {wait: $s}", True),
    ("root: {wait: {seconds: $s}}", True),
    ("root: {once: {do: {succeed: {}}, until: $until}}", True),
    ("root: {fail: {reason: $why}}", True),
    ("root: {succeed: {}, on_failure: {retry: $n, then: $then, timeout: $s}}", True),
    ("root: {navigate: {goal: $spot, tolerance: $s}}", True),
    ("root: {navigate: {goal: [$obj.x, $obj.y]}}", True),
    ("root: {follow_route: {waypoints: [[0, 0], $spot, [$obj.x, 1]]}}", True),
    ("root: {photograph: {target: {x: $obj.x, y: 1, id: b}}}", True),
    ("root: {photograph: {target: $obj}}", True),
    ("root: {for_each: {items: $items, as: i, do: {log: '{i}'}}}", True),
    ("root: {for_each: {items: [$n, 3], as: i, do: {succeed: {}}}}", True),
    ("root: {sequence: [{set: {k: 0}}, {set: {k: {expr: 'k + n'}, d: {a: [$n, $k]}}}]}", True),
    (
        "subtrees: {t: {params: {p: {type: int}}, root: {wait: $p}}}\n"
        "root: {use: t, with: {p: $n}}",
        True,
    ),
    ("subtrees: {t: {root: {succeed: {}}}}", True),  # a library: subtrees, no root
    ("root: {log: '{{literal}} {n + 1} {len(\"}\")}'}", True),
    ("root: {log: {message: 'n is {n}', level: warn}}", True),
    ("root: {check: 'n > 1'}", True),
    ("guards: [{when: 'battery < 0.2', do: {return_to_dock: {}}}]\nroot: {succeed: {}}", True),
    ("root: {parallel: {policy: {n: 1}, children: [{succeed: {}}, {running: {}}]}}", True),
    ("root: {invert: {do: {succeed: {}}}}", True),
    ("root: {fail: 3}", True),
    (
        "root: {state_machine: {initial: a, states: {a: {do: {succeed: {}}, on: {success: "
        "done}}}}}",
        True,
    ),
    # misspelt keys where the language has a closed set
    ("root: {retry: {times: 2, do: {succeed: {}}, tiems: 3}}", False),
    ("root: {log: {message: hi, levle: warn}}", False),
    ("root: {succeed: {}, on_failure: {retry: 1, thn: skip}}", False),
    ("root: {state_machine: {initial: a, states: {a: {do: {succeed: {}}, onn: {}}}}}", False),
    ("root: {parallel: {children: [{succeed: {}}], polcy: all}}", False),
    ("guards: [{when: 'true', do: {succeed: {}}, then: 1}]\nroot: {succeed: {}}", False),
    ("subtrees: {t: {root: {succeed: {}}, parms: {}}}\nroot: {use: t}", False),
    ("root: {for_each: {items: [1], as: i, do: {succeed: {}}, each: 1}}", False),
    # wrong values
    ("root: {navigate: {goal: '$'}}", False),
    ("root: {set: {'1x': 1}}", False),
    ("root: {set: {robot: 1}}", False),
    ("root: {set: {k: {expr: null}}}", False),
    ("root: {set: {k: '$5 off'}}", False),
    ("root: {log: 'a } b'}", False),
    ("root: {log: 'a { } b'}", False),
    ("root: {log: {message: hi, level: loud}}", False),
    ("root: {repeat: {times: 0, do: {succeed: {}}}}", False),
    ("root: {navigate: {goal: [1, 2]}, with: {a: 1}}", False),
    ("root: {navigate: {goal: [1, 2], output: robot}}", False),
    ("root: {for_each: {items: [1], as: time, do: {succeed: {}}}}", False),
    ("root: {succeed: {}, on_failure: retry}", False),
    ("root: {succeed: {}, name: two words}", False),
    ("root: {use: two words}", False),
    ("root: {follow_route: {waypoints: []}}", False),
    ("root: {photograph: {target: {x: 1}}}", False),
    (
        "subtrees: {t: {params: {p: {type: int, default: many}}, root: {succeed: {}}}}\n"
        "root: {use: t}",
        False,
    ),
    ("root: {succeed: [1]}", False),
    ("root: {navigate: }", False),  # no body: no goal
    ("root: {return_to_dock: }", True),
    ("root: {state_machine: {initial: done, states: {done: {do: {succeed: {}}}}}}", False),
]


@pytest.mark.parametrize(("body", "valid"), AGREEMENT, ids=[b for b, _ in AGREEMENT])
def test_schema_agrees_with_the_compiler(body: str, valid: bool) -> None:
    text = f"mission: m\n{_PARAMS}{body}\n"
    try:
        compile_document(text, "snippet.yaml")
        compiles = True
    except MissionError:
        compiles = False
    assert compiles == valid, "the case's expectation is not the compiler's"
    found = problems(load_yaml_text(text, "snippet.yaml").to_python())
    assert (found == []) == valid, found


# --------------------------------------------------------------------------- the schema itself


def test_node_types_are_the_compilers() -> None:
    """The schema has a body for exactly the language's own node types (those Eva's
    builders build; a plugin may add more)."""
    own = {
        kind
        for kind, builder in default_registry().nodes.items()
        if builder.__module__.startswith("eva_missions.")
    }
    assert own == set(LANGUAGE_NODES)
    assert own <= set(registered()[1])


def test_a_plugins_node_type_takes_any_body_and_its_skill_is_described() -> None:
    base = default_registry()
    registry = Registry(dict(base.skills), dict(base.nodes), dict(base.origins))
    registry.add_node("cooldown", lambda compiler, body, kind, name: None, "plugin 1.0")
    lux = Arg("lux", "float", REQUIRED, "light level", "lx", 0.0, 1e5)
    registry = registry.with_skills(
        [Manifest("check_lighting", "measure light", (lux,), factory=lambda n, a: None)],
        "plugin 1.0",
    )
    validator = jsonschema.Draft202012Validator(mission_schema(registry))

    def check(root: Any) -> list[str]:
        return problems({"mission": "m", "root": root}, validator)

    assert check({"cooldown": {"seconds": 5, "do": {"succeed": {}}}}) == []
    assert check({"check_lighting": {"lux": 300}}) == []
    assert check({"check_lighting": {"lux": "$level"}}) == []
    assert check({"check_lighting": {"lux": -1}}) and check({"check_lighting": {}})
    assert check({"cooldown": {}, "with": {}})  # with: only use / include


def test_keys_are_the_compilers() -> None:
    skills, kinds = registered()
    node = SCHEMA["$defs"]["node"]
    assert set(node["properties"]) == set(kinds) | set(skills) | set(MODIFIERS)
    assert {"navigate", "follow_route"} <= set(skills)
    assert tuple(SCHEMA["properties"]) == MISSION_KEYS
    subtree = SCHEMA["properties"]["subtrees"]["additionalProperties"]
    assert set(subtree["properties"]) == set(SUBTREE_KEYS)
    typed = SCHEMA["$defs"]["param"]["then"]
    assert set(typed["properties"]) == set(PARAM_KEYS)


def test_cli_prints_the_schema_and_it_is_draft_2020_12(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert cli.main(["schema"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed == SCHEMA
    assert printed["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert validator_for(printed) is jsonschema.Draft202012Validator
    jsonschema.Draft202012Validator.check_schema(printed)  # against the metaschema
