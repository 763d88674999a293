"""The registry: which skills and language nodes a mission may use.

Both come from Python entry points, so that a package installed beside Eva extends it
without editing it; Eva's own skills and nodes register the same way (pyproject.toml):

- group ``eva_missions.skills``: the entry point's name is the skill's name in mission
  files; its object is a skill class carrying a ``manifest`` (or a ``Manifest`` itself,
  whose ``factory`` builds the leaf).
- group ``eva_missions.nodes``: the name is a node type of the language; the object is a
  builder ``fn(compiler, body, kind, name) -> Behaviour | None`` (see
  ``eva_missions.language.builders``).

Nothing registers by being imported. The compiler, the validator, ``eva skills``,
``eva schema`` and the generated docs all read one ``Registry``, by default the one
``default_registry()`` loads once per process. A plugin that cannot be loaded, or a name
registered twice, is a ``PluginError`` naming the entry point and its distribution.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from eva_missions.manifest import Manifest

if TYPE_CHECKING:
    import importlib.metadata

    import py_trees

    from eva_missions.language.compiler import Compiler
    from eva_missions.language.yaml_loader import Node

    Builder = Callable[[Compiler, Node, str, str], py_trees.behaviour.Behaviour | None]
else:
    Builder = Callable[..., Any]

SKILL_GROUP = "eva_missions.skills"
NODE_GROUP = "eva_missions.nodes"
# A node type every installation has: without it Eva's own entry points are missing
# (a source tree that was never installed, or an install older than the entry points).
_CORE_NODE = "sequence"


class PluginError(Exception):
    """A skill or node plugin that cannot be used; the message is one line."""


@dataclass
class Registry:
    """Skills by name, node builders by node type, and where each came from."""

    skills: dict[str, Manifest] = field(default_factory=dict)
    nodes: dict[str, Builder] = field(default_factory=dict)
    origins: dict[str, str] = field(default_factory=dict)  # name -> "distribution version"

    def add_skill(self, manifest: Manifest, origin: str = "") -> None:
        """Add a skill; a name already taken by a skill or a node is a PluginError."""
        self._claim(manifest.name, origin)
        if manifest.factory is None:
            raise PluginError(f"skill '{manifest.name}'{_from(origin)} has no factory")
        self.skills[manifest.name] = manifest

    def add_node(self, kind: str, builder: Builder, origin: str = "") -> None:
        """Add a node type; a name already taken by a skill or a node is a PluginError."""
        self._claim(kind, origin)
        if not callable(builder):
            raise PluginError(f"node '{kind}'{_from(origin)} is not a builder function")
        self.nodes[kind] = builder

    def names(self) -> list[str]:
        """Every node type and skill, sorted (for 'unknown node' hints)."""
        return sorted([*self.nodes, *self.skills])

    def with_skills(self, manifests: Iterable[Manifest], origin: str = "") -> Registry:
        """A copy with more skills (the original is unchanged)."""
        copy = Registry(dict(self.skills), dict(self.nodes), dict(self.origins))
        for manifest in manifests:
            copy.add_skill(manifest, origin)
        return copy

    def _claim(self, name: str, origin: str) -> None:
        if name in self.skills or name in self.nodes:
            first = self.origins.get(name, "")
            raise PluginError(
                f"'{name}' is registered twice ({first or 'unknown'} and {origin or 'unknown'})"
            )
        self.origins[name] = origin


def load_registry(
    entry_points: Callable[[str], Iterable[importlib.metadata.EntryPoint]] | None = None,
) -> Registry:
    """Load every skill and node entry point installed in this environment."""
    select = entry_points or _installed
    registry = Registry()
    for point in sorted(select(NODE_GROUP), key=lambda p: p.name):
        registry.add_node(point.name, _load(point, "node"), _origin(point))
    if _CORE_NODE not in registry.nodes:
        raise PluginError(
            "Eva's own entry points are missing: install the project (pip install -e .)"
        )
    for point in sorted(select(SKILL_GROUP), key=lambda p: p.name):
        registry.add_skill(_manifest_of(point, _load(point, "skill")), _origin(point))
    return registry


@functools.cache
def default_registry() -> Registry:
    """The installed skills and nodes, loaded on first use and kept for the process."""
    return load_registry()


def skill_registry() -> dict[str, Manifest]:
    """The default registry's skills by name."""
    return default_registry().skills


def _installed(group: str) -> Iterable[importlib.metadata.EntryPoint]:
    import importlib.metadata  # about 30 ms: only commands that compile missions pay it

    return importlib.metadata.entry_points(group=group)


def _load(point: importlib.metadata.EntryPoint, what: str) -> Any:
    try:
        return point.load()
    except Exception as exc:  # a broken plugin must name itself, not crash the command
        reason = f"{type(exc).__name__}: {exc}".splitlines()[0]
        raise PluginError(
            f"{what} plugin '{point.name}'{_from(_origin(point))} cannot be loaded from "
            f"'{point.value}' ({reason})"
        ) from None


def _manifest_of(point: importlib.metadata.EntryPoint, loaded: Any) -> Manifest:
    manifest = loaded if isinstance(loaded, Manifest) else getattr(loaded, "manifest", None)
    if not isinstance(manifest, Manifest):
        raise PluginError(
            f"skill plugin '{point.name}'{_from(_origin(point))}: '{point.value}' is neither "
            "a Manifest nor a class with a 'manifest'"
        )
    if manifest.name != point.name:
        raise PluginError(
            f"skill plugin '{point.name}'{_from(_origin(point))}: its manifest is named "
            f"'{manifest.name}' (the entry point's name must be the skill's name)"
        )
    return manifest


def _origin(point: importlib.metadata.EntryPoint) -> str:
    dist = point.dist
    return _dist_origin(dist) if dist is not None else ""


@functools.lru_cache(maxsize=64)
def _dist_origin(dist: importlib.metadata.Distribution) -> str:
    # Each name and version reads and parses the distribution's METADATA file again: 40
    # entry points of one distribution cost about 0.2 s without this cache.
    return f"{dist.name} {dist.version}"


def _from(origin: str) -> str:
    return f" (from {origin})" if origin else ""
