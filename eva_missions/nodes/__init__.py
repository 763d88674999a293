"""The mission language's own behaviour-tree nodes (one concept per module).

All of them take the run-time :class:`~eva_missions.context.MissionContext` in
``setup(context=ctx)`` and read time only from ``ctx.now()`` (the backend's clock).
:mod:`eva_missions.nodes.suspend` holds the one halt-but-keep-progress mechanism that the
executive's pause, guards and teleop override share.
"""

from eva_missions.nodes.suspend import resume_tree, suspend_tree

__all__ = ["resume_tree", "suspend_tree"]
