"""A skill that needs what the robot lacks fails ``unsupported`` at once (``Skill.needs``
against world_info's capabilities): ``detect_obstacles`` on a robot without scans (a ROS
robot whose scan topic is misnamed) succeeded with no obstacles, a wrong result."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from node_doubles import FakeBackend, Runner, compile_text
from py_trees.common import Status

MISSION = "mission: m\nroot:\n  detect_obstacles: {action: start}\n"


class NoScanBackend(FakeBackend):
    info: dict[str, Any] = {"capabilities": ["navigate", "velocity", "battery"]}

    def call(self, service: str, request: dict[str, Any]) -> dict[str, Any]:
        return {"ok": True, "obstacles": []}  # what a perception service with no scans says


def test_detect_obstacles_without_scans_is_unsupported(tmp_path: Path) -> None:
    runner = Runner(compile_text(tmp_path, MISSION))
    runner.backend = runner.ctx.backend = NoScanBackend()  # type: ignore[assignment]
    assert runner.run(5) == Status.FAILURE
    (end,) = runner.events("skill_end")
    assert end["detail"]["reason"] == "unsupported"
    (failure,) = runner.events("skill_failure")
    assert failure["detail"]["message"] == "this robot has no scan"


class NoCameraBackend(FakeBackend):
    """A backend that answers a call with "unsupported: ..." (a ROS robot's camera topic
    that never delivered, say)."""

    info: dict[str, Any] = {"capabilities": ["navigate", "velocity", "scan"]}

    def call(self, service: str, request: dict[str, Any]) -> dict[str, Any]:
        from eva_missions.transport.errors import RemoteError

        raise RemoteError(
            f"eva/eva/srv/{service}: unsupported: camera/rgb: no image ever arrived on /nope"
        )


def test_unsupported_from_the_backend_is_said_once(tmp_path: Path) -> None:
    runner = Runner(compile_text(tmp_path, MISSION))
    runner.backend = runner.ctx.backend = NoCameraBackend()  # type: ignore[assignment]
    runner.run(5)
    (failure,) = runner.events("skill_failure")
    assert failure["detail"]["reason"] == "unsupported"
    assert failure["detail"]["message"] == "camera/rgb: no image ever arrived on /nope"
