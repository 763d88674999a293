"""The behaviour tree as monitors receive it (``eva/<robot>/mission/tree``).

A node is ``{"name", "type", "status", "children"}``, nested as the tree is. The
executive publishes the tree at every status change, so a large tree's message is built
every tick: :class:`TreeMessages` writes it from JSON fragments cached for each node
(its name and type, escaped once) with only the statuses filled in per call, several times
faster than building the dicts and encoding them. Its bytes are exactly those of
``protocol.encode({"tree": tree_record(root)})``. Children are read at each message, so a
composite whose children changed is published as it is now (a compiled mission's tree
is fixed; a tree built by hand need not be).
"""

from __future__ import annotations

import json
from typing import Any

from py_trees.behaviour import Behaviour
from py_trees.common import Status

from eva_missions import protocol

_STATUS = {status: status.name for status in Status}


def tree_record(node: Behaviour) -> dict[str, Any]:
    """The tree under ``node`` as plain data (what :class:`TreeMessages` encodes)."""
    return {
        "name": node.name,
        "type": type(node).__name__,
        "status": node.status.name,
        "children": [tree_record(child) for child in node.children],
    }


class TreeMessages:
    """The tree topic's messages for one executive's tree.

    Each node's fragment is kept here, not on the node: an attribute added to a node
    after its construction makes CPython give up the node class's shared attribute
    table for it, and every later tick of that node pays for it. Fragments are held
    as long as this object is (the executive's: for its mission's tree).
    """

    def __init__(self) -> None:
        self._heads: dict[Behaviour, tuple[str, str]] = {}  # node: (its name, fragment)

    def message(self, root: Behaviour) -> bytes:
        """``{"v": SCHEMA_VERSION, "tree": ...}`` as JSON bytes."""
        pieces = ['{"v":', str(protocol.SCHEMA_VERSION), ',"tree":']
        self._write(root, pieces)
        pieces.append("}")
        return "".join(pieces).encode()

    def _write(self, node: Behaviour, pieces: list[str]) -> None:
        pieces.append(self._head(node))
        pieces.append(_STATUS[node.status])
        children = node.children
        if not children:
            pieces.append('","children":[]}')
            return
        pieces.append('","children":[')
        for child in children:
            self._write(child, pieces)
            pieces.append(",")
        pieces[-1] = "]}"  # the last child's comma closes the list

    def _head(self, node: Behaviour) -> str:
        """``{"name":...,"type":...,"status":"`` for ``node``, escaped as json.dumps
        does; made again if the node was renamed."""
        cached = self._heads.get(node)
        if cached is None or cached[0] != node.name:
            fragment = (
                f'{{"name":{json.dumps(node.name)},"type":{json.dumps(type(node).__name__)},'
                '"status":"'
            )
            cached = self._heads[node] = (node.name, fragment)
        return cached[1]
