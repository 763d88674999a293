"""Teleoperation on the real simulator over zenoh: priority over autonomy, dead-man stop."""

from __future__ import annotations

import math
import time

from eva_missions import protocol


def _put(backend, key: str, message: dict) -> None:
    backend.session.put(key, protocol.encode(message))


def _step(backend, seconds: float) -> dict:
    snapshot = {}
    for _ in range(round(seconds / 0.1)):
        snapshot = backend.advance(0.1)
    return snapshot


def _wait_for_teleop(backend, active: bool, within_s: float = 5.0) -> None:
    """Publications and the next step query travel apart: wait (wall) until the switch is taken."""
    deadline = time.monotonic() + within_s
    while backend.call("state")["teleop"] is not active:
        assert time.monotonic() < deadline, f"teleop never became {active}"
        time.sleep(0.02)


def test_teleop_drives_and_the_dead_man_stops_the_robot(sim_process, backend_of) -> None:
    backend = backend_of(sim_process())
    keys = backend.keys
    _put(backend, keys.teleop_takeover, {"active": True})
    _wait_for_teleop(backend, True)
    for _ in range(5):  # commands at 10 Hz for 0.5 s
        _put(backend, keys.cmd_vel, {"linear": 0.2, "angular": 0.0})
        snapshot = _step(backend, 0.1)
    assert snapshot["teleop"] is True
    assert snapshot["velocity"]["linear"] > 0.1
    moving_at = backend.pose
    snapshot = _step(backend, 0.6)  # no more commands: stopped within the 0.5 s dead-man
    assert snapshot["velocity"]["linear"] == 0.0
    stopped_at = backend.pose
    _step(backend, 1.0)
    assert math.dist(backend.pose[:2], stopped_at[:2]) < 0.005
    assert math.dist(stopped_at[:2], moving_at[:2]) < 0.2 * 0.6 + 0.02


def test_a_takeover_its_tool_stops_keeping_up_ends_by_itself(sim_process, backend_of) -> None:
    # a console or eva teleop killed while it holds the takeover cannot release it: the
    # backend ends a takeover with no teleop message for TAKEOVER_LEASE_S (3 s wall)
    backend = backend_of(sim_process())
    _put(backend, backend.keys.teleop_takeover, {"active": True})
    _wait_for_teleop(backend, True)
    held_until = time.monotonic() + 4.0
    while time.monotonic() < held_until:  # a live tool: cmd_vel at 10 Hz keeps it
        _put(backend, backend.keys.cmd_vel, {"linear": 0.0, "angular": 0.0})
        time.sleep(0.1)
    assert backend.call("state")["teleop"] is True
    silent = time.monotonic()
    _wait_for_teleop(backend, False, within_s=10.0)
    assert time.monotonic() - silent >= 2.5  # not before the lease ran out


def test_takeover_cancels_the_autonomous_goal_and_takes_priority(sim_process, backend_of) -> None:
    backend = backend_of(sim_process())
    goal_id, rejection = backend.send_goal("navigate", {"pose": [2.75, -0.8]})
    assert rejection is None
    _step(backend, 1.0)
    assert backend.goal_status(goal_id)["status"] == protocol.EXECUTING
    _put(backend, backend.keys.teleop_takeover, {"active": True})
    _wait_for_teleop(backend, True)
    _put(backend, backend.keys.cmd_vel, {"linear": 0.0, "angular": 0.5})
    time.sleep(0.05)
    snapshot = _step(backend, 0.2)
    assert backend.goal_status(goal_id)["status"] == protocol.CANCELED
    assert snapshot["velocity"]["angular"] > 0.4 and snapshot["velocity"]["linear"] == 0.0
    _put(backend, backend.keys.teleop_takeover, {"active": False})
    _wait_for_teleop(backend, False)
    _put(backend, backend.keys.cmd_vel, {"linear": 0.2, "angular": 0.0})
    time.sleep(0.05)
    snapshot = _step(backend, 0.3)
    assert snapshot["teleop"] is False
    assert snapshot["velocity"]["linear"] == 0.0  # cmd_vel is ignored without takeover


def test_a_release_without_a_takeover_leaves_the_autonomous_goal_alone(
    sim_process, backend_of
) -> None:
    """eva teleop says 'released' when it links: the mission's goal must drive on."""
    backend = backend_of(sim_process())
    goal_id, rejection = backend.send_goal("navigate", {"pose": [2.75, -0.8]})
    assert rejection is None
    _step(backend, 1.0)
    _put(backend, backend.keys.teleop_takeover, {"active": False})
    time.sleep(0.5)  # wall: a publication and the next step travel apart
    snapshot = _step(backend, 1.0)
    assert backend.goal_status(goal_id)["status"] == protocol.EXECUTING
    assert snapshot["velocity"]["linear"] > 0.05 and snapshot["teleop"] is False


def test_cancelled_goal_stops_the_robot_within_half_a_second(sim_process, backend_of) -> None:
    backend = backend_of(sim_process())
    goal_id, _ = backend.send_goal("navigate", {"pose": [2.75, -0.8]})
    _step(backend, 3.0)
    assert (
        abs(backend.snapshot["velocity"]["linear"]) + abs(backend.snapshot["velocity"]["angular"])
        > 0
    )
    backend.cancel_goal("navigate", goal_id)
    snapshot = _step(backend, 0.5)
    assert snapshot["velocity"] == {"linear": 0.0, "angular": 0.0}
    assert backend.goal_status(goal_id)["status"] == protocol.CANCELED


def test_kidnapped_robot_is_reported_and_localisation_recovers(sim_process, backend_of) -> None:
    backend = backend_of(sim_process(extra=("--test-services",)))
    backend.call("kidnap", {"pose": [2.5, -1.5, 0.0]})
    goal_id, _ = backend.send_goal("rotate", {"angle": 6.0, "speed": 0.8})
    spreads = []
    for _ in range(400):
        snapshot = backend.advance(0.1)
        spreads.append(snapshot["localisation"]["spread"])
        if (
            math.dist(backend.pose[:2], (2.5, -1.5)) < 0.3
            and not snapshot["localisation"]["diverged"]
        ):
            break
        if (
            backend.goal_status(goal_id)
            and backend.goal_status(goal_id)["status"] != protocol.EXECUTING
        ):
            goal_id, _ = backend.send_goal("rotate", {"angle": 6.0, "speed": 0.8})
    assert math.dist(backend.pose[:2], (2.5, -1.5)) < 0.3, (
        f"estimate {backend.pose}, spreads {spreads[-5:]}"
    )
