"""The backend contract, checked against every driver (``drivers.DRIVERS``).

Each test talks to real backend processes over real Zenoh through the executive's own
client (``eva_missions.backend.Backend``). Times are backend time unless said otherwise.
"""

from __future__ import annotations

import math
import time
from typing import Any

import cv2
import numpy as np
import pytest
from conformance.drivers import (  # noqa: F401 - fixtures
    backend_proc,
    client_of,
    driver_name,
    fresh_backend,
    needs,
    site_of,
)

from eva_backend.driver import CAPABILITIES
from eva_backend.goals import RETENTION_S
from eva_backend.messages import Reason
from eva_missions import protocol
from eva_missions.gridmap import GridMap
from eva_missions.transport.errors import BackendLost, RemoteError
from eva_missions.transport.session import open_session


def _advance(backend: Any, seconds: float) -> dict[str, Any]:
    snapshot: dict[str, Any] = {}
    for _ in range(max(1, round(seconds / 0.1))):
        snapshot = backend.advance(0.1)
    return snapshot


def _until_done(backend: Any, goal_id: str, limit_s: float) -> dict[str, Any]:
    end = backend.time + limit_s
    while backend.time < end:
        backend.advance(0.1)
        status = backend.goal_status(goal_id)
        if status and status["status"] in protocol.TERMINAL_STATES:
            return status
    raise AssertionError(f"goal {goal_id} still running after {limit_s} s")


def _until_moving(backend: Any, goal_id: str, limit_s: float = 30.0) -> None:
    """Until the robot moves on its goal. How soon is no part of the contract, and a
    loaded machine delays a goal's way through ROS: the limit is generous."""
    end = backend.time + limit_s
    status = backend.goal_status(goal_id)
    while _speed(backend.advance(0.1)) < 0.05 and backend.time < end:
        status = backend.goal_status(goal_id) or status
        if status and status["status"] in protocol.TERMINAL_STATES:
            break  # ended without moving: its result says why (kept before it ages out)
    assert _speed(backend.snapshot) >= 0.05, f"never moved: {status}"


def _speed(snapshot: dict[str, Any]) -> float:
    velocity = snapshot["velocity"]
    return abs(velocity["linear"]) + abs(velocity["angular"])


def _still_within(backend: Any, limit_s: float) -> bool:
    """Advance until the robot has stood still for 0.5 s; False past ``limit_s``."""
    end, still_since = backend.time + limit_s, None
    while backend.time < end:
        if _speed(backend.advance(0.1)) > 1e-3:
            still_since = None
        elif still_since is None:
            still_since = backend.time
        elif backend.time - still_since >= 0.5:
            return True
    return False


def _raw_goal(backend: Any, action: str, goal_id: str, goal: Any) -> dict[str, Any]:
    return backend.rpc.call(
        backend.keys.action(action, "send_goal"),
        {"goal_id": goal_id, "goal": goal, "owner": backend.owner},
    )


# -- description and state ----------------------------------------------------------------
def test_world_info_sends_the_map_over_the_wire(backend_proc, client_of) -> None:
    backend = client_of(backend_proc)
    info = backend.info
    grid = GridMap.from_wire(info["map"])  # no file path: the map itself
    assert grid.resolution > 0 and grid.width > 10 and grid.height > 10
    assert grid.free.any() and grid.occupied.any()
    assert isinstance(info["lockstep"], bool) and isinstance(info["t"], (int, float))
    capabilities = set(info["capabilities"])
    # the vocabulary of drivers, and the server's "teleop" (on velocity)
    assert "navigate" in capabilities, capabilities
    assert capabilities <= {*CAPABILITIES, "teleop"}, capabilities
    assert isinstance(info["world"], str) and info["world"]


def test_snapshot_has_every_field(backend_proc, client_of) -> None:
    backend = client_of(backend_proc)
    snapshot = backend.call("state")
    assert snapshot["v"] == protocol.SCHEMA_VERSION
    for key in (
        "t",
        "pose",
        "velocity",
        "battery",
        "charging",
        "gas",
        "teleop",
        "localisation",
        "goals",
    ):
        assert key in snapshot, key
    pose = snapshot["pose"]
    assert {"t", "x", "y", "yaw"} <= set(pose) and len(pose["cov"]) == 9
    assert set(snapshot["velocity"]) == {"linear", "angular"}
    assert {"spread", "diverged", "divergences"} <= set(snapshot["localisation"])
    assert snapshot["localisation"]["divergences"] >= 0  # the SDK's latch, every driver
    assert isinstance(snapshot["goals"], dict)


def test_declared_sensors_report(backend_proc, client_of) -> None:
    """A capability in world_info is a promise: a robot that declares gas or battery has
    its reading in the snapshot within 3 s of backend time (a driver that declared them
    and reported nothing left missions waiting for their timeout)."""
    backend = client_of(backend_proc)
    needs(backend, "gas", "battery")
    declared = set(backend.info["capabilities"]) & {"gas", "battery"}
    end = backend.time + 3.0
    snapshot = backend.advance(0.1)
    while any(snapshot[key] is None for key in declared) and backend.time < end:
        snapshot = backend.advance(0.1)
    for key in sorted(declared):
        assert snapshot[key] is not None, f"{key} declared, but the snapshot's {key} is null"


def test_clock_advances_with_backend_time(backend_proc, client_of) -> None:
    backend = client_of(backend_proc)
    t0 = backend.time
    _advance(backend, 1.0)
    # ten advances of 0.1 s: each lets at least 0.1 s pass; on a free-running backend each
    # may overshoot by up to one of its loop periods (and a loaded machine's delay)
    assert 0.95 <= backend.time - t0 <= 2.0


def test_malformed_requests_get_a_clear_error(backend_proc, client_of) -> None:
    backend = client_of(backend_proc)
    with pytest.raises(RemoteError, match="bad request"):
        backend.rpc.call_raw(backend.keys.service("state"), b"not json")
    with pytest.raises(RemoteError, match="bad request"):
        backend.rpc.call(backend.keys.service("view_poses"), {"target": "here"})
    answer = _raw_goal(backend, "navigate", "conf-bad-1", {"pose": [1, "a"]})
    assert answer["accepted"] is False and answer["reason"] == Reason.INVALID_GOAL
    with pytest.raises(RemoteError, match="'goal' must be an object"):
        backend.rpc.call(
            backend.keys.action("navigate", "send_goal"), {"goal_id": "conf-bad-2", "goal": 5}
        )


# -- goals --------------------------------------------------------------------------------
def test_goal_in_a_wall_is_rejected_with_a_reason(backend_proc, client_of) -> None:
    site = site_of(backend_proc)
    backend = client_of(backend_proc)
    _, reason = backend.send_goal("navigate", {"pose": [*site.in_a_wall, 0.0]})
    assert reason == Reason.INVALID_GOAL
    # far beyond any map: invalid, where a driver's grid arithmetic overflowed (a
    # backend error on the ROS 1 bridge)
    _, reason = backend.send_goal("navigate", {"pose": [1e308, -1e308, 0.0]})
    assert reason == Reason.INVALID_GOAL
    _, reason = backend.send_goal("circle", {"center": [1e300, 0.0], "radius": 0.5})
    assert reason == Reason.INVALID_GOAL


def test_duplicate_goal_ids_are_rejected(backend_proc, client_of) -> None:
    backend = client_of(backend_proc)
    needs(backend, "rotate", "velocity")
    first = _raw_goal(backend, "rotate", "conf-dup", {"angle": 0.3, "speed": 0.5})
    assert first["accepted"] is True
    second = _raw_goal(backend, "rotate", "conf-dup", {"angle": 0.3, "speed": 0.5})
    assert second["accepted"] is False and second["reason"] == Reason.DUPLICATE_GOAL
    _until_done(backend, "conf-dup", 20)


def test_a_new_motion_goal_preempts_the_running_one(backend_proc, client_of) -> None:
    backend = client_of(backend_proc)
    needs(backend, "rotate", "velocity")
    first, reason = backend.send_goal("rotate", {"angle": 6.0, "speed": 0.5})
    assert reason is None
    _advance(backend, 0.5)
    second, reason = backend.send_goal("rotate", {"angle": -0.3, "speed": 0.5})
    assert reason is None
    backend.advance(0.1)
    old = backend.goal_status(first)
    assert old["status"] == protocol.ABORTED and old["result"]["reason"] == Reason.PREEMPTED
    assert _until_done(backend, second, 20)["status"] == protocol.SUCCEEDED


def test_cancel_stops_the_robot_within_half_a_second(backend_proc, client_of) -> None:
    site = site_of(backend_proc)
    backend = client_of(backend_proc)
    goal_id, reason = backend.send_goal("navigate", {"pose": [*site.free_spot, 0.0]})
    assert reason is None
    _until_moving(backend, goal_id)
    backend.cancel_goal("navigate", goal_id)
    canceled_at = backend.time
    while _speed(backend.advance(0.1)) > 1e-3:
        assert backend.time - canceled_at <= 0.5 + 0.1, "still moving 0.5 s after cancel"
    assert backend.goal_status(goal_id)["status"] == protocol.CANCELED


def test_navigate_succeeds_and_results_are_retained(backend_proc, client_of) -> None:
    """A goal stays in snapshots for RETENTION_S (5 s) of backend time after it ends.

    The end falls between the last snapshot that showed the goal running and the first
    that showed it done. Snapshots are sampled until the goal is gone, and every one
    must agree with the rule for any end in that interval: a free-running backend on a
    loaded machine may space the samples out, never bend the rule."""
    site = site_of(backend_proc)
    backend = client_of(backend_proc)
    goal_id, reason = backend.send_goal("navigate", {"pose": [*site.home, 0.0]})
    assert reason is None
    running_at, end = backend.time, backend.time + 90
    while backend.time < end:
        backend.advance(0.1)
        status = backend.goal_status(goal_id)
        if status and status["status"] in protocol.TERMINAL_STATES:
            break
        running_at = backend.time
    assert status and status["status"] == protocol.SUCCEEDED, status
    seen_done = backend.time
    assert math.dist(backend.pose[:2], site.home) <= 0.25
    last_present = seen_done
    while backend.goal_status(goal_id) is not None:
        assert backend.goal_status(goal_id)["status"] == protocol.SUCCEEDED
        last_present = backend.time
        assert last_present <= seen_done + RETENTION_S + 0.15, "kept past the retention"
        backend.advance(0.1)
    gone = backend.time
    assert gone > running_at + RETENTION_S - 0.15, f"gone {gone - running_at:.2f} s after"
    # Gone from snapshots, but `result` still answers for any goal of the lifetime.
    kept = backend.rpc.call(backend.keys.action("navigate", "result"), {"goal_id": goal_id})
    assert kept["status"] == protocol.SUCCEEDED
    unknown = backend.rpc.call(backend.keys.action("navigate", "result"), {"goal_id": "nope"})
    assert unknown["status"] == "unknown"


# -- services -----------------------------------------------------------------------------
def test_view_poses_ranks_reachable_views(backend_proc, client_of) -> None:
    site = site_of(backend_proc)
    backend = client_of(backend_proc)
    answer = backend.call(
        "view_poses", {"target": list(site.free_spot), "radius": 1.0, "candidates": 10}
    )
    candidates = answer["candidates"]
    assert len(candidates) == 10
    first = candidates[0]
    assert first["fits"] and first["path_length"] is not None
    assert set(first) >= {"pose", "path_length", "line_of_sight", "fits"}
    x, y, yaw = first["pose"]
    assert math.isclose(math.dist((x, y), site.free_spot), 1.0, abs_tol=0.01)
    facing = math.atan2(site.free_spot[1] - y, site.free_spot[0] - x)
    assert abs(math.remainder(yaw - facing, 2 * math.pi)) < 0.01


PLAN_BOUND_S = 1.5  # wall seconds a srv/plan answer may take (one plan; tens of ms on vg12)


def test_plan_answers_within_a_bound_or_says_unsupported(backend_proc, client_of) -> None:
    """``srv/plan``: a driver with ``plan`` answers the planned path length from the
    estimated pose within the bound (at least the straight line, and not absurdly
    more on this open room), refuses a point in a wall; one without says unsupported."""
    site = site_of(backend_proc)
    backend = client_of(backend_proc)
    backend.advance(0.1)
    x, y, _ = backend.pose  # where the planner starts
    started = time.monotonic()
    answer = backend.plan(site.free_spot, timeout_s=PLAN_BOUND_S)
    elapsed = time.monotonic() - started
    if "plan" not in backend.info["capabilities"]:
        assert answer["reachable"] is False and answer["length"] is None
        assert answer["reason"] == Reason.UNSUPPORTED
        assert backend.plan_length(site.free_spot) is None
        return
    assert elapsed < PLAN_BOUND_S
    straight = math.dist((x, y), site.free_spot)
    assert answer["reachable"] is True and answer.get("reason") is None, answer
    assert straight - 0.1 <= answer["length"] <= 1.5 * straight + 1.0, (answer, straight)
    assert backend.plan_length(site.free_spot) == pytest.approx(answer["length"], abs=0.2)
    wall = backend.plan(site.in_a_wall, timeout_s=PLAN_BOUND_S)
    assert wall["reachable"] is False and wall["length"] is None
    assert wall["reason"] == Reason.INVALID_GOAL
    with pytest.raises(RemoteError, match="bad request"):
        backend.rpc.call(backend.keys.service("plan"), {"goal": [1.0, "a"]})


def test_perception_maps_the_driver_scans(backend_proc, client_of) -> None:
    backend = client_of(backend_proc)
    needs(backend, "scan")
    # The contract is about a robot standing in the empty room: an earlier test on this
    # backend may have left it turning (a ROS robot's pose then lags its scans).
    assert _still_within(backend, 5.0), "the robot never stood still"
    assert backend.call("perception", {"op": "start", "method": "expected_range", "reset": True})[
        "ok"
    ]
    _advance(backend, 1.0)
    snapshot = backend.call("perception", {"op": "snapshot"})
    assert snapshot["ok"] and snapshot["method"] == "expected_range"
    assert snapshot["obstacles"] == []  # the empty room: nothing new
    assert backend.call("perception", {"op": "stop"})["ok"]
    assert backend.call("perception", {"op": "fly"})["ok"] is False


def test_camera_frames_are_png_with_their_geometry(backend_proc, client_of) -> None:
    backend = client_of(backend_proc)
    needs(backend, "camera/rgb")
    png, meta = backend.call_raw("camera/rgb")
    image = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    assert image is not None and image.shape[1] == meta["width"]
    assert image.shape[0] == meta["height"] and 30 < meta["hfov_deg"] < 120
    assert len(meta["pose"]) == 3


# -- liveliness and the dead-men ----------------------------------------------------------
def test_teleop_dead_man_stops_the_robot(backend_proc, client_of) -> None:
    backend = client_of(backend_proc)
    needs(backend, "velocity")
    keys = backend.keys
    backend.session.put(keys.teleop_takeover, protocol.encode({"active": True}))
    try:
        moving = False
        for _ in range(10):
            backend.session.put(keys.cmd_vel, protocol.encode({"linear": 0.0, "angular": 0.5}))
            moving = moving or _speed(backend.advance(0.1)) > 0.1
        assert moving
        last_command = backend.time
        while _speed(backend.advance(0.1)) > 1e-3:
            assert backend.time - last_command <= 0.5 + 0.3, "teleop dead-man did not stop it"
    finally:
        backend.session.put(keys.teleop_takeover, protocol.encode({"active": False}))
        backend.advance(0.1)


def test_executive_dead_man_stops_the_robot_within_a_second(fresh_backend, client_of) -> None:
    site = site_of(fresh_backend)
    watcher = client_of(fresh_backend)  # a second client watches; it owns nothing
    session = open_session(connect=[fresh_backend.endpoint])
    from eva_missions.backend import Backend

    owner = Backend(session, fresh_backend.robot)
    owner.connect(30.0)
    goal_id, reason = owner.send_goal("navigate", {"pose": [*site.free_spot, 0.0]})
    assert reason is None
    _until_moving(owner, goal_id)
    session.close()  # the executive vanishes: its liveliness token goes with it
    gone = time.monotonic()
    while time.monotonic() - gone < 3.0:
        snapshot = watcher.call("state")
        goal = snapshot["goals"].get(goal_id)
        if _speed(snapshot) < 1e-3 and goal and goal["status"] == protocol.CANCELED:
            break
        time.sleep(0.05)
    stopped_after = time.monotonic() - gone
    assert goal and goal["status"] == protocol.CANCELED, goal
    assert goal["result"]["reason"] == Reason.EXECUTIVE_LOST
    assert stopped_after <= 1.0, f"robot stopped {stopped_after:.2f} s after the executive died"


def test_a_killed_backend_is_backend_lost(fresh_backend, client_of) -> None:
    backend = client_of(fresh_backend)
    backend.advance(0.1)
    getattr(fresh_backend, "kill", fresh_backend.stop)()  # SIGKILL where the handle can
    gone = time.monotonic()
    with pytest.raises(BackendLost):
        while time.monotonic() - gone < 5.0:
            backend.advance(0.1)
    assert time.monotonic() - gone <= 2.5


# -- closed-loop motion (native on the simulator, in the SDK on velocity-only drivers) ----
def test_recovery_spin_turns_the_robot(backend_proc, client_of) -> None:
    backend = client_of(backend_proc)
    needs(backend, "recovery", "velocity")
    goal_id, reason = backend.send_goal("recovery", {"kind": "spin"})
    assert reason is None
    turned, last = 0.0, backend.pose[2]
    end = backend.time + 30
    while backend.time < end:
        backend.advance(0.1)
        yaw = backend.pose[2]
        turned += abs(math.remainder(yaw - last, 2 * math.pi))
        last = yaw
        status = backend.goal_status(goal_id)
        if status and status["status"] in protocol.TERMINAL_STATES:
            break
    assert status["status"] == protocol.SUCCEEDED, status
    assert turned > 1.0  # it really turned (the spin angle is the navigator's)


def test_circle_drives_around_a_point_closed_loop(backend_proc, client_of) -> None:
    site = site_of(backend_proc)
    backend = client_of(backend_proc)
    needs(backend, "circle", "velocity")
    center, radius = site.circle_center, 0.5
    views = backend.call(
        "view_poses",
        {
            "target": list(center),
            "radius": radius,
            "candidates": 12,
            "heading": "tangent",
            "size": 0.1,
        },
    )
    start = views["candidates"][0]
    assert start["fits"] and start["path_length"] is not None
    goal_id, reason = backend.send_goal("navigate", {"pose": start["pose"]})
    assert reason is None and _until_done(backend, goal_id, 90)["status"] == protocol.SUCCEEDED
    goal_id, reason = backend.send_goal("circle", {"center": list(center), "radius": radius})
    assert reason is None
    distances = []
    end = backend.time + 120
    while backend.time < end:
        backend.advance(0.1)
        distances.append(math.dist(backend.pose[:2], center))
        status = backend.goal_status(goal_id)
        if status and status["status"] in protocol.TERMINAL_STATES:
            break
    assert status["status"] == protocol.SUCCEEDED, status
    assert status["result"]["arc_deg_done"] >= 90, status
    assert min(distances) > radius - 0.15 and max(distances) < radius + 0.45
