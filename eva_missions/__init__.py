"""Eva Missions: the mission executive for inspection robots.

Embedding API: ``compile_mission(path) -> CompiledMission`` (``.tree`` is a
``py_trees.trees.BehaviourTree``; compiling connects to nothing) and ``Executive``,
which ticks a compiled mission against a ``Backend`` on the backend's clock.
"""

from eva_missions.language.compiler import CompiledMission, compile_mission

__all__ = ["CompiledMission", "Executive", "compile_mission"]


def __getattr__(name: str):
    if name == "Executive":  # imported lazily: it pulls in the transport
        from eva_missions.executive import Executive

        return Executive
    raise AttributeError(name)
