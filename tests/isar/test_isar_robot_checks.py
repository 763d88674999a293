"""The adapter's own checks of what ISAR sends, on a real ``eva sim`` in lockstep (no
ISAR process): missions it cannot carry out are infeasible, named by task, before the
robot moves; a robot another Eva mission drives is busy; a mission id sent again keeps
the earlier report."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from isar_harness import ISAR_ID, Simulator, write_world

pytestmark = pytest.mark.xdist_group("isar")


@pytest.fixture(scope="module")
def robot(tmp_path_factory) -> Iterator:
    from eva_isar.robotinterface import Robot

    root = tmp_path_factory.mktemp("robot_checks")
    sim = Simulator(root / "sim", world=str(write_world(root / "world")))  # lockstep
    patch = pytest.MonkeyPatch()
    patch.setenv("EVA_ISAR_CONNECT", sim.endpoint)
    patch.setenv("EVA_ISAR_REPORTS", str(root / "reports"))
    adapter = Robot(robot_name="eva-sim", isar_id=ISAR_ID)
    try:
        yield adapter, sim
    finally:
        adapter.close()
        sim.close()
        patch.undo()


def _image(task_id: str, quaternion=(0.0, 0.0, 0.0, 1.0)):
    from alitra import Frame, Orientation, Pose, Position
    from robot_interface.models.mission.task import TakeImage

    frame = Frame("robot")
    pose = Pose(
        position=Position(0.5, 0.0, 0.0, frame),
        orientation=Orientation(*quaternion, frame),
        frame=frame,
    )
    return TakeImage(id=task_id, robot_pose=pose, target=Position(1.0, -1.5, 0.0, frame))


def _mission(mission_id: str, *tasks):
    from robot_interface.models.mission.mission import Mission

    return Mission(id=mission_id, name=mission_id, tasks=list(tasks))


def test_a_zero_norm_orientation_is_infeasible_naming_the_task(robot) -> None:
    from robot_interface.models.exceptions.robot_exceptions import (
        RobotInfeasibleMissionException,
    )

    adapter, _ = robot
    with pytest.raises(RobotInfeasibleMissionException, match="task q1: bad orientation"):
        adapter.initiate_mission(_mission("quat", _image("q1", (0.0, 0.0, 0.0, 0.0))))


def test_two_tasks_of_one_id_are_infeasible(robot) -> None:
    from robot_interface.models.exceptions.robot_exceptions import (
        RobotInfeasibleMissionException,
    )

    adapter, _ = robot
    with pytest.raises(RobotInfeasibleMissionException, match="task ids used twice: d1"):
        adapter.initiate_mission(_mission("dup", _image("d1"), _image("d1")))


def test_a_robot_another_eva_mission_drives_is_busy(robot) -> None:
    from robot_interface.models.exceptions.robot_exceptions import RobotException
    from robot_interface.models.mission.status import RobotStatus

    from eva_missions.backend import Backend
    from eva_missions.transport.session import open_session

    adapter, sim = robot
    with open_session(connect=[sim.endpoint]) as session:
        other = Backend(session, "eva")  # another executive: eva run on the same backend
        try:
            other.connect(20.0)
            goal_id, rejection = other.send_goal("navigate", {"pose": [-1.0, 0.5]})
            assert rejection is None
            adapter._state_at = 0.0  # (its state is cached for a moment)
            assert adapter.robot_status() == RobotStatus.Busy
            with pytest.raises(RobotException, match="another Eva mission or an operator"):
                adapter.initiate_mission(_mission("busy", _image("b1")))
            other.cancel_goal("navigate", goal_id)
            adapter._state_at = 0.0
            assert adapter.robot_status() == RobotStatus.Available
        finally:
            other.close()


def test_a_mission_id_sent_again_keeps_the_earlier_report(tmp_path: Path) -> None:
    from eva_isar.robotinterface import _fresh_folder

    first = tmp_path / "m1"
    assert _fresh_folder(first) == first
    first.mkdir()
    assert _fresh_folder(first) == tmp_path / "m1-2"
    (tmp_path / "m1-2").mkdir()
    assert _fresh_folder(first) == tmp_path / "m1-3"
