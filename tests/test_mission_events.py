"""The executive's control plane without a browser: every journal event published on
``mission/event`` in order, never failing the mission when the session is gone; and
``goto {replace: true}`` / ``goto_cancel`` withdrawing the goal a ``goto_queue`` drives
(its navigate goal cancelled, the skill going on) on a real zenoh control plane."""

from __future__ import annotations

import itertools
import re
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from conftest import eva, wait_until
from node_doubles import FakeBackend

from eva_missions import protocol
from eva_missions.context import MissionContext
from eva_missions.control import ControlServer
from eva_missions.executive import SUCCESS, Executive
from eva_missions.language.compiler import compile_mission
from eva_missions.protocol import Keys
from eva_missions.transport.errors import RemoteError
from eva_missions.transport.rpc import RpcClient
from eva_missions.transport.session import free_loopback_endpoint, open_session

ROBOT = "eva"
WALL_PER_TICK_S = 0.01  # the fake robot's clock is paced, so that commands meet a running goal
REACH_S = 3.0  # backend seconds a fake navigate goal takes to succeed


class NavBackend(FakeBackend):
    """A fake robot whose navigate goals succeed after REACH_S unless cancelled."""

    pose = (0.0, 0.0, 0.0)
    info: dict[str, Any] = {}

    def __init__(self) -> None:
        super().__init__()
        self.goals: dict[str, dict[str, Any]] = {}
        self._ids = itertools.count(1)
        self.lock = threading.Lock()

    def advance(self, dt: float) -> None:
        time.sleep(WALL_PER_TICK_S)
        super().advance(dt)
        with self.lock:
            for goal in self.goals.values():
                if goal["status"] == protocol.EXECUTING and self.time - goal["t0"] >= REACH_S:
                    goal["status"] = protocol.SUCCEEDED

    def send_goal(self, action: str, goal: dict[str, Any]) -> tuple[str, str | None]:
        goal_id = f"{action}-{next(self._ids)}"
        self.goals_sent += 1
        with self.lock:
            self.goals[goal_id] = {
                "pose": goal["pose"],
                "t0": self.time,
                "status": protocol.EXECUTING,
            }
        return goal_id, None

    def goal_status(self, goal_id: str) -> dict[str, Any]:
        with self.lock:
            return {"status": self.goals[goal_id]["status"], "feedback": {}, "result": {}}

    def cancel_goal(self, action: str, goal_id: str) -> None:
        with self.lock:
            self.goals[goal_id]["status"] = protocol.CANCELED

    def driving(self) -> list[float] | None:
        """The pose of the goal being driven now, if any."""
        with self.lock:
            running = [g["pose"] for g in self.goals.values() if g["status"] == protocol.EXECUTING]
        return running[-1] if running else None


class Plane:
    """An executive on a real control plane (its session listens on a free endpoint) and
    a client session: an operator tool subscribed to ``mission/event``."""

    def __init__(self, tmp: Path, mission: str, backend: Any) -> None:
        path = tmp / "mission.yaml"
        path.write_text(mission)
        endpoint = free_loopback_endpoint()
        self.session = open_session(listen=[endpoint])
        self.control = ControlServer(self.session, ROBOT)
        self.context = MissionContext(backend, tmp)
        self.executive = Executive(
            compile_mission(path), backend, self.context, 0.1, control=self.control
        )
        self.executive.setup()
        self.tool = open_session(connect=[endpoint])
        self.received: list[dict[str, Any]] = []
        self._sub = self.tool.declare_subscriber(
            Keys(ROBOT).mission("event"),
            lambda sample: self.received.append(protocol.decode(sample.payload.to_bytes())),
        )
        self.rpc = RpcClient(self.tool, 3.0)
        assert wait_until(lambda: self.control.event_listeners, 5), "no matching subscriber"
        self.result: Any = None
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        self.result = self.executive.run(max_sim_s=120.0)

    def start(self) -> Plane:
        self._thread.start()
        return self

    def command(self, name: str, request: dict[str, Any] | None = None) -> dict[str, Any]:
        return self.rpc.call(Keys(ROBOT).mission(name), request or {})

    def events(self, kind: str) -> list[dict[str, Any]]:
        return [e for e in self.context.events if e["type"] == kind]

    def finish(self, timeout: float = 30.0) -> Any:
        self._thread.join(timeout)
        assert not self._thread.is_alive(), "the mission did not end"
        return self.result

    def close(self) -> None:
        self.executive.request_cancel()
        if self._thread.is_alive():
            self._thread.join(10)
        self._sub.undeclare()
        self.control.close()
        self.tool.close()
        self.session.close()


@pytest.fixture
def plane(tmp_path: Path) -> Iterator:
    made: list[Plane] = []

    def make(mission: str, backend: Any) -> Plane:
        made.append(Plane(tmp_path, mission, backend))
        return made[-1]

    yield make
    for p in made:
        p.close()


EVENTS_MISSION = """\
mission: events
root:
  sequence:
    - wait: 0.3
    - parallel: {policy: all, children: [{wait: 0.2}, {wait: 0.4}]}
    - wait: 0.1
"""


def test_a_subscriber_receives_every_journal_event_in_order(plane) -> None:
    p = plane(EVENTS_MISSION, NavBackend()).start()
    assert p.finish().status == SUCCESS
    journal = [dict(e) for e in p.context.events]
    assert journal[0]["type"] == "mission_start" and journal[-1]["type"] == "mission_end"
    assert len(journal) > 10  # status changes of every node, start and end
    assert wait_until(lambda: len(p.received) >= len(journal), 5), (len(p.received), journal)
    received = [{k: v for k, v in e.items() if k != "v"} for e in p.received]
    assert received == journal  # each event once, as journaled, in order


def test_publishing_never_fails_the_mission_when_the_session_is_gone(tmp_path: Path) -> None:
    endpoint = free_loopback_endpoint()
    session = open_session(listen=[endpoint])
    control = ControlServer(session, ROBOT)
    context = MissionContext(NavBackend(), tmp_path)
    context.event_sink = control.publish_event
    session.close()
    control.event_listeners = True  # as if a console still listened
    event = context.record("checkpoint_reached", "route", index=0)
    assert context.events[-1] == event
    assert control.events_failed == 1
    control.close()


GOTO_MISSION = """\
mission: goto
root:
  goto_queue: {idle_s: 4}
"""


def _goals(events: list[dict[str, Any]]) -> list[list[float]]:
    return [e["detail"]["goal"] for e in events]


def test_goto_replace_and_cancel_withdraw_the_goal_being_driven(plane) -> None:
    backend = NavBackend()
    p = plane(GOTO_MISSION, backend).start()
    assert p.command("goto", {"goal": [1.0, 0.0]})["ok"]
    assert wait_until(lambda: backend.driving() == [1.0, 0.0], 5)
    answer = p.command("goto", {"goal": [2.0, 0.0], "replace": True})
    assert answer["ok"] and answer["dropped"] == 0
    assert wait_until(lambda: backend.driving() == [2.0, 0.0], 5)
    first = next(g for g in backend.goals.values() if g["pose"] == [1.0, 0.0])
    assert first["status"] == protocol.CANCELED  # its navigate goal was cancelled
    assert wait_until(lambda: p.events("goto_reached"), 10), p.context.events[-5:]
    assert _goals(p.events("goto_replaced")) == [[1.0, 0.0]]
    assert _goals(p.events("goto_reached")) == [[2.0, 0.0]]  # the first is never reached

    # two queued behind a third being driven: a replace cancels it and drops the other
    for goal in ([3.0, 0.0], [4.0, 0.0]):
        p.command("goto", {"goal": goal})
    assert wait_until(lambda: backend.driving() == [3.0, 0.0], 5)
    assert p.command("goto", {"goal": [5.0, 0.0], "replace": True})["dropped"] == 1
    assert wait_until(lambda: backend.driving() == [5.0, 0.0], 5)
    dropped = p.events("goto_dropped")
    assert [(e["detail"]["goal"], e["detail"]["reason"]) for e in dropped] == [
        ([4.0, 0.0], "replaced")
    ]
    assert _goals(p.events("goto_replaced")) == [[1.0, 0.0], [3.0, 0.0]]

    # goto_cancel (the console's Esc): the robot's goal is cancelled, nothing follows
    assert p.command("goto_cancel")["ok"]
    assert wait_until(lambda: backend.driving() is None, 5)
    assert wait_until(lambda: p.events("goto_cancelled"), 5)
    assert _goals(p.events("goto_cancelled")) == [[5.0, 0.0]]
    # the skill never failed: it waits idle_s for more goals and succeeds
    assert p.finish().status == SUCCESS
    assert not p.events("skill_failure")
    assert _goals(p.events("goto_reached")) == [[2.0, 0.0]]
    published = [e["type"] for e in p.received]
    for kind in ("goto_replaced", "goto_dropped", "goto_cancelled", "goto_reached"):
        assert kind in published, kind


@pytest.mark.parametrize(
    ("request_", "words"),
    [
        ({"goal": ["a", 1]}, "goal must be [x, y] or [x, y, yaw]"),
        ({"goal": [1.0, float("inf")]}, "finite numbers"),
        ({"goal": [1.0, 2.0], "replace": "yes"}, "replace must be true or false"),
    ],
)
def test_a_bad_goto_is_refused_and_the_mission_goes_on(plane, request_, words) -> None:
    p = plane(GOTO_MISSION, NavBackend()).start()
    with pytest.raises(RemoteError, match=words.replace("[", r"\[").replace("]", r"\]")):
        p.command("goto", request_)
    assert p.finish().status == SUCCESS


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (("goto",), "give the goal X Y [YAW] (or --cancel)"),
        (("goto", "1", "2", "--cancel"), "--cancel takes no X Y and no --replace"),
        (("goto", "1", "nan"), "X, Y and YAW must be finite numbers"),
    ],
)
def test_eva_goto_bad_arguments_are_one_line(args: tuple[str, ...], words: str) -> None:
    result = eva(*args, "--connect", free_loopback_endpoint(), timeout=30)
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip() == f"eva goto: {words}", result.stderr


def test_goto_and_capture_are_refused_by_a_mission_that_would_never_act_on_them(plane) -> None:
    """Accepted, they would say ok=True, queued=1 and never happen (eva goto to a patrol)."""
    p = plane("mission: still\nroot:\n  wait: 30\n", NavBackend()).start()
    refusal = r"this mission takes no goto goals \(no goto_queue skill\): none would run$"
    with pytest.raises(RemoteError, match=refusal):
        p.command("goto", {"goal": [1.0, 0.0]})
    with pytest.raises(RemoteError, match="no save_frames skill"):
        p.command("capture")
    assert not p.events("goto_received")


class MappedNavBackend(NavBackend):
    """NavBackend on a 6 m x 4 m map (origin (-1, -2)) with a wall across x = 3."""

    def __init__(self) -> None:
        super().__init__()
        import numpy as np

        from eva_backend.server import encode_map
        from eva_missions.gridmap import FREE, OCCUPIED, UNKNOWN, GridMap

        grid = np.full((80, 120), FREE, dtype=np.int8)
        grid[:, 80:82] = OCCUPIED  # x from 3.0 to 3.1
        grid[:10, :10] = UNKNOWN
        self.info = {"map": encode_map(GridMap(grid, 0.05, (-1.0, -2.0))).to_wire()}


@pytest.mark.parametrize(
    ("goal", "words"),
    [
        ([3.05, 0.0], "goal (3.05, 0) is in a wall"),
        ([50.0, 50.0], "goal (50, 50) is off the map (x -1 to 5, y -2 to 2)"),
        ([-0.9, -1.9], "goal (-0.9, -1.9) is in unknown space of the map"),
    ],
)
def test_a_goto_goal_the_map_rules_out_is_refused_at_once(plane, goal, words) -> None:
    """Accepted, it was dropped minutes later as goto_skipped, and the run still said
    plain SUCCESS."""
    p = plane(GOTO_MISSION, MappedNavBackend()).start()
    with pytest.raises(RemoteError, match=re.escape(words)):
        p.command("goto", {"goal": goal})
    assert p.command("goto", {"goal": [1.0, 0.0]})["ok"]  # a free one is queued
    assert p.finish().status == SUCCESS
    assert _goals(p.events("goto_received")) == [[1.0, 0.0]]


def test_goto_cancel_is_refused_by_a_mission_without_a_goto_queue(plane) -> None:
    p = plane("mission: still\nroot:\n  wait: 30\n", NavBackend()).start()
    with pytest.raises(RemoteError, match=r"no goto_queue skill"):
        p.command("goto_cancel")  # it said ok=True, dropped=0


def test_goto_cancel_with_nothing_queued_or_driven_changes_nothing(plane) -> None:
    p = plane(GOTO_MISSION, NavBackend()).start()
    answer = p.command("goto_cancel")  # eva goto --cancel then exits 1
    assert answer["ok"] is False and answer["dropped"] == 0 and answer["driving"] is False
    assert p.finish().status == SUCCESS


def test_goto_cancel_after_the_goal_was_reached_changes_nothing(plane) -> None:
    p = plane(GOTO_MISSION, NavBackend()).start()
    assert p.command("goto", {"goal": [1.0, 0.0]})["ok"]
    assert wait_until(lambda: p.events("goto_reached"), 10)
    answer = p.command("goto_cancel")
    assert answer["ok"] is False and answer["driving"] is False, answer
    assert p.finish().status == SUCCESS
