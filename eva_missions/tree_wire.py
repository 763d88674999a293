"""The behaviour tree as monitors receive it (``eva/<robot>/exec/tree``).

A node is ``{"name", "type", "status", "children"}``, nested as the tree is. The
executive publishes the tree at every status change, so a large tree's message is built
every tick: :func:`tree_message` writes it from JSON fragments cached on each node (its
name and type, escaped once) with only the statuses filled in per call, several times
faster than building the dicts and encoding them. Its bytes are exactly those of
``protocol.encode({"tree": tree_record(root)})``; children are read live, so a subtree
that changes its children (``for_each``) is published as it is now.
"""

from __future__ import annotations

import json
from typing import Any

from py_trees.behaviour import Behaviour
from py_trees.common import Status

from eva_missions import protocol

_STATUS = {status: status.name for status in Status}
_HEAD = "_eva_wire_head"  # the cached fragment's attribute on a node: (name, fragment)


def tree_record(node: Behaviour) -> dict[str, Any]:
    """The tree under ``node`` as plain data (what :func:`tree_message` encodes)."""
    return {
        "name": node.name,
        "type": type(node).__name__,
        "status": node.status.name,
        "children": [tree_record(child) for child in node.children],
    }


def tree_message(root: Behaviour) -> bytes:
    """The tree topic's message: ``{"v": SCHEMA_VERSION, "tree": ...}`` as JSON bytes."""
    pieces = ['{"v":', str(protocol.SCHEMA_VERSION), ',"tree":']
    _write(root, pieces)
    pieces.append("}")
    return "".join(pieces).encode()


def _write(node: Behaviour, pieces: list[str]) -> None:
    pieces.append(_head(node))
    pieces.append(_STATUS[node.status])
    children = node.children
    if not children:
        pieces.append('","children":[]}')
        return
    pieces.append('","children":[')
    for child in children:
        _write(child, pieces)
        pieces.append(",")
    pieces[-1] = "]}"  # the last child's comma closes the list


def _head(node: Behaviour) -> str:
    """``{"name":...,"type":...,"status":"`` for ``node``, escaped as json.dumps does;
    made again if the node was renamed."""
    cached: tuple[str, str] | None = node.__dict__.get(_HEAD)
    if cached is None or cached[0] != node.name:
        fragment = (
            f'{{"name":{json.dumps(node.name)},"type":{json.dumps(type(node).__name__)},"status":"'
        )
        cached = (node.name, fragment)
        node.__dict__[_HEAD] = cached
    return cached[1]
