"""ISAR tasks -> one Eva mission document (a mapping the compiler takes in memory).

Each task is one node of the root ``sequence``, named ``t<i>`` and wrapped in
``on_failure: skip``: a failed task is recorded and the mission goes on (ISAR's
``partially_successful``). Per task type:

* ``take_image`` / ``take_thermal_image``: ``navigate`` to the task's robot pose with the
  heading that faces the target (``t<i>_go``), then ``capture`` toward the target with
  the RGB or IR camera (``t<i>_shot``). When the pose is not free (``invalid_goal``) or
  the map blocks the line of sight (``no_line_of_sight``), ``photograph`` picks its own
  view pose and takes the photo (``t<i>_view``; the inspection's description says so);
  any other failure (``unreachable``, ``blocked``, ...) fails the task;
* ``take_co2_measurement``: ``gas_check`` at the pose (``t<i>_gas``): the mean of the
  robot's detector readings, in the detector's own unit;
* ``return_to_home``: ``return_to_dock`` without charging (``t<i>_home``).

Nothing here imports ISAR: :mod:`eva_isar.robotinterface` turns ISAR's task models into
:class:`TaskSpec` records first.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

from eva_missions.geometry import heading_to

IMAGE, THERMAL, CO2, HOME = (
    "take_image",
    "take_thermal_image",
    "take_co2_measurement",
    "return_to_home",
)
TASK_TYPES = (IMAGE, THERMAL, CO2, HOME)
FALLBACK_REASONS = ("invalid_goal", "no_line_of_sight")
GAS_SAMPLES = 4  # readings averaged at 2 Hz: 2 s at the pose
MAX_TASKS = 500  # far more than an inspection round; the compiler's budgets still apply


class TranslationError(ValueError):
    """The mission cannot be expressed for Eva; the message is one line."""


@dataclass(frozen=True)
class TaskSpec:
    """One ISAR task in Eva's map frame: ``pose`` ``(x, y, yaw)``, ``target`` ``(x, y)``."""

    task_id: str
    kind: str
    pose: tuple[float, float, float] | None = None
    target: tuple[float, float] | None = None


def node_name(index: int) -> str:
    return f"t{index}"


def facing(pose: tuple[float, float, float], target: tuple[float, float]) -> float:
    """The heading at ``pose`` that faces ``target`` (the pose's own yaw when on it)."""
    dx, dy = target[0] - pose[0], target[1] - pose[1]
    return heading_to(pose[:2], target) if math.hypot(dx, dy) > 1e-6 else pose[2]


def mission_name(mission_id: str) -> str:
    """An Eva mission name for ISAR's mission id (identifier characters only)."""
    stem = re.sub(r"[^A-Za-z0-9_]", "_", mission_id)[:60]
    return f"isar_{stem}" if stem else "isar_mission"


def build_document(mission_id: str, tasks: list[TaskSpec]) -> dict[str, Any]:
    """The Eva mission document for ISAR's mission; TranslationError when impossible."""
    if not tasks:
        raise TranslationError("the mission has no tasks")
    if len(tasks) > MAX_TASKS:
        raise TranslationError(f"the mission has {len(tasks)} tasks (at most {MAX_TASKS})")
    nodes = [_task_node(index, task) for index, task in enumerate(tasks)]
    return {
        "mission": mission_name(mission_id),
        "description": f"ISAR mission {mission_id}"[:200],
        "root": {"sequence": nodes},
    }


def _task_node(index: int, task: TaskSpec) -> dict[str, Any]:
    name = node_name(index)
    if task.kind in (IMAGE, THERMAL):
        body = _image_node(name, task)
    elif task.kind == CO2:
        if task.pose is None:
            raise TranslationError(f"task {task.task_id}: a CO2 measurement needs a pose")
        body = {
            "gas_check": {"at": _pose(task.pose), "samples": GAS_SAMPLES, "output": f"{name}_gas"},
            "name": f"{name}_gas",
        }
        return {"sequence": [body], "name": name, "on_failure": "skip"}
    elif task.kind == HOME:
        body = {"return_to_dock": {"charge": False}, "name": f"{name}_home"}
        return {"sequence": [body], "name": name, "on_failure": "skip"}
    else:
        raise TranslationError(f"task {task.task_id}: type '{task.kind}' is not supported")
    return {**body, "name": name, "on_failure": "skip"}


def _image_node(name: str, task: TaskSpec) -> dict[str, Any]:
    if task.pose is None or task.target is None:
        raise TranslationError(f"task {task.task_id}: an image needs a robot pose and a target")
    camera = "ir" if task.kind == THERMAL else "rgb"
    x, y, _ = task.pose
    goal = [x, y, facing(task.pose, task.target)]
    target = [float(task.target[0]), float(task.target[1])]
    reasons = ", ".join(f"'{r}'" for r in FALLBACK_REASONS)
    return {
        "fallback": [
            {
                "sequence": [
                    {"navigate": {"goal": _pose(goal)}, "name": f"{name}_go"},
                    {
                        "capture": {
                            "target": target,
                            "camera": camera,
                            "stem": name,
                            "output": f"{name}_shot",
                        },
                        "name": f"{name}_shot",
                    },
                ]
            },
            {
                "sequence": [
                    {"check": f"last_failure.reason in [{reasons}]", "name": f"{name}_why"},
                    {
                        "photograph": {
                            "target": target,
                            "camera": camera,
                            "output": f"{name}_view",
                        },
                        "name": f"{name}_view",
                    },
                ]
            },
        ]
    }


def _pose(values: Any) -> list[float]:
    return [round(float(v), 6) for v in values]
