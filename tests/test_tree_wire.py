"""The tree topic's message: cached fragments give the bytes of the plain encoding."""

from __future__ import annotations

import json

import py_trees
from hypothesis import given, settings
from hypothesis import strategies as st
from py_trees.common import Status

from eva_missions import protocol
from eva_missions.tree_wire import TreeMessages, tree_record

NAMES = st.text(min_size=0, max_size=12)  # quotes, backslashes, control and non-ASCII too


def _plain(root: py_trees.behaviour.Behaviour) -> bytes:
    return protocol.encode({"tree": tree_record(root)})


def _tree(names: list[str]) -> py_trees.composites.Sequence:
    """A sequence of a selector of leaves and more leaves, named from ``names``."""
    leaves = [py_trees.behaviours.Running(name) for name in names]
    inner = py_trees.composites.Selector('inner "sel"', memory=False, children=leaves[:3])
    return py_trees.composites.Sequence("root", memory=True, children=[inner, *leaves[3:]])


@settings(max_examples=60, deadline=None)
@given(names=st.lists(NAMES, min_size=0, max_size=8), ticks=st.integers(0, 3))
def test_the_message_is_the_plain_encoding(names: list[str], ticks: int) -> None:
    root = _tree(names)
    tree_message = TreeMessages().message
    for _ in range(ticks):
        root.tick_once()
        assert tree_message(root) == _plain(root)
    assert tree_message(root) == _plain(root)
    assert json.loads(tree_message(root))["tree"] == tree_record(root)


def test_statuses_renames_and_new_children_are_published_as_they_are_now() -> None:
    root = _tree(["a", "b", "c", "d"])
    tree_message = TreeMessages().message
    before = tree_message(root)
    root.tick_once()
    assert tree_message(root) != before  # the statuses are read per call
    assert json.loads(tree_message(root))["tree"]["status"] == Status.RUNNING.name
    leaf = root.children[1]
    leaf.name = 'renamed "d"\n'
    assert tree_message(root) == _plain(root)  # a renamed node's fragment is made again
    root.add_child(py_trees.behaviours.Success("late"))  # children are read live
    root.children[0].remove_all_children()  # an empty composite: children []
    assert tree_message(root) == _plain(root)
    assert json.loads(tree_message(root))["tree"]["children"][0]["children"] == []
