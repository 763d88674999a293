"""The simulator as a driver of the backend SDK (:mod:`eva_backend`).

Everything the protocol needs beyond the simulation itself (goal table, preemption,
retention, snapshot, clock, dead-men, map on the wire, perception, view poses) is the
SDK's; this adapter only reports the simulation's estimated state and passes commands on.
The simulation's own in-process goal API (``Simulation.send_goal``) runs the activities;
the SDK's goal table sits above it, with one simulation goal per protocol goal.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np

from eva_backend.driver import CAPABILITIES, Driver, MotionGoal, Unsupported
from eva_backend.messages import (
    BatteryState,
    Detector,
    Frame,
    GasReading,
    Localisation,
    PlanLength,
    Pose,
    Progress,
    Reason,
    RobotInfo,
    Scan,
    SiteGas,
    Twist,
)
from sim_backend.simulator import Simulation


class _SimGoal(MotionGoal):
    def __init__(self, sim: Simulation, goal_id: str, action: str) -> None:
        self._sim = sim
        self._id = goal_id
        self._action = action

    def poll(self) -> Progress:
        """The simulation's goal; a running navigate goal's feedback carries the
        navigator's path as ``plan`` (the same array until it replans)."""
        goal = self._sim.goals[self._id]
        feedback = goal.feedback.copy()
        path = self._sim.planned_path
        if self._action == "navigate" and self._sim.motion_goal == self._id and path is not None:
            feedback["plan"] = path  # type: ignore[typeddict-item]  # an array; the SDK lists it
        return Progress(goal.status, feedback, goal.result.copy())

    def cancel(self) -> None:
        self._sim.cancel_goal(self._id)


class SimDriver(Driver):
    capabilities = frozenset(CAPABILITIES)

    def __init__(
        self,
        sim: Simulation,
        truth_path: Path | None = None,
        test_services: bool = False,
        sdk_motion: bool = False,
    ) -> None:
        """``sdk_motion``: declare only ``navigate`` and ``dock`` as native goals, so that
        the SDK runs ``rotate``, ``circle`` and ``recovery`` closed loop on velocity
        commands, as it does for a robot without them (the conformance suite checks that
        path on the simulator)."""
        if sdk_motion:
            self.capabilities = frozenset(CAPABILITIES) - {"rotate", "circle", "recovery"}
        self.sim = sim
        self.spec = sim.spec
        self.truth_path = truth_path
        self.test_services = test_services
        self._ids = itertools.count(1)
        self._scans: list[Scan] = []
        self._site: list[SiteGas] = []
        self._odom: dict[str, Any] | None = None

    # -- time and state -------------------------------------------------------------------
    def now(self) -> float:
        return self.sim.t

    def advance(self, dt: float) -> None:
        self.sim.step(dt)
        self._drain_outbox()

    def settle(self) -> None:
        self.sim.settle()

    def pose(self) -> Pose:
        x, y, yaw = self.sim.estimated_pose
        cov = tuple(float(c) for c in np.asarray(self.sim.pose_cov).ravel())
        return Pose(self.sim.t, x, y, yaw, cov)

    def velocity(self) -> Twist:
        return Twist(self.sim.body.state.v, self.sim.body.state.w)

    def localisation(self) -> Localisation:
        sim = self.sim
        return Localisation(float(sim.localisation.spread()), sim.lost, sim.divergences)

    def battery(self) -> BatteryState:
        return BatteryState(self.sim.t, self.sim.battery.level, self.sim.charging)

    def gas(self) -> GasReading | None:
        if self.sim.last_gas is None or self.sim.last_gas_t is None:
            return None
        x, y, _ = self.sim.estimated_pose
        return GasReading(self.sim.last_gas_t, self.sim.last_gas, x, y)

    def grid_map(self) -> Any:
        return self.sim.world.grid

    def info(self) -> RobotInfo:
        world = self.sim.world
        return RobotInfo(
            world=world.name,
            start=world.start,
            dock=world.dock or None,
            gas_detectors=tuple(Detector(d.id, d.position) for d in world.gas_detectors),
        )

    def costmap(self) -> Any:
        return self.sim.navigator.costmap

    @property
    def planner_params(self) -> Any:
        return self.sim.navigator.params.planner

    @property
    def nav_params(self) -> Any:
        return self.sim.navigator.params

    def odometry(self) -> dict[str, Any]:
        return self._odom or self.sim.odometry.to_message(self.sim.t)

    # -- sensors --------------------------------------------------------------------------
    def _drain_outbox(self) -> None:
        for kind, message in self.sim.outbox:
            if kind == "scan":
                self._scans.append(_scan_of(message))
            elif kind.startswith("site:"):
                self._site.append(
                    SiteGas(
                        message["t"], message["id"], tuple(message["position"]), message["level"]
                    )
                )
            elif kind == "odom":
                self._odom = message
        self.sim.outbox.clear()

    def take_scans(self) -> list[Scan]:
        scans, self._scans = self._scans, []
        return scans

    def take_site_readings(self) -> list[SiteGas]:
        site, self._site = self._site, []
        return site

    def camera(self, kind: str) -> Frame:
        from sim_backend import camera

        sim = self.sim
        if kind == "rgb":
            image = camera.render_rgb(sim.world.grid, sim.visible_obstacles(), sim.body.pose)
        elif kind == "ir":
            # the gas field, not the bare leaks: a filament plume is drawn as it disperses
            image = camera.render_ir(
                sim.world.grid, sim.visible_obstacles(), sim.gas, sim.body.pose
            )
        else:
            raise Unsupported(f"camera/{kind}: no such camera")
        return Frame(
            sim.t,
            camera.encode_png(image),
            int(image.shape[1]),
            int(image.shape[0]),
            sim.spec.camera_hfov_deg,
            sim.estimated_pose,
        )

    def plan_length(self, goal: tuple[float, float]) -> PlanLength:
        """The navigator's own planner on its costmap (map + what the LiDAR saw) from the
        estimated pose, as ``navigate`` would plan it; nothing moves."""
        from sim_backend.planner import check_goal, path_length, plan

        nav = self.sim.navigator
        problem = check_goal(nav.costmap, goal)
        if problem is not None:
            return PlanLength(False, None, Reason.INVALID_GOAL, getattr(problem, "message", None))
        x, y, _ = self.sim.estimated_pose
        path = plan(nav.costmap, (x, y), goal, nav.params.planner)
        if path is not None:
            return PlanLength(True, path_length(path))
        static = plan(nav.costmap, (x, y), goal, nav.params.planner, dynamic=False)
        if static is None:
            return PlanLength(False, None, Reason.UNREACHABLE, "no route to it on the map")
        return PlanLength(
            True,
            path_length(static),
            Reason.BLOCKED,
            "obstacles the robot sees block every route now; length on the map",
        )

    # -- commands -------------------------------------------------------------------------
    def start_goal(self, action: str, goal: dict[str, Any]) -> MotionGoal | str:
        self.sim.teleop_active = False  # an activity drives now, not velocity commands
        goal_id = f"sdk-{next(self._ids)}"
        reason = self.sim.send_goal(goal_id, action, goal)
        return reason if reason is not None else _SimGoal(self.sim, goal_id, action)

    def set_velocity(self, linear: float, angular: float) -> None:
        # The simulation's velocity path is its teleop input (with its own 0.5 s dead-man):
        # the SDK sends a command every step while a velocity goal or teleop drives.
        self.sim.teleop_active = True
        self.sim.teleop(linear, angular)

    def stop(self) -> None:
        if self.sim.motion_goal is not None:
            self.sim.cancel_goal(self.sim.motion_goal)
        self.sim.teleop(0.0, 0.0)

    def set_teleop(self, active: bool) -> None:
        self.sim.set_takeover(active)
        if not active:
            self.sim.teleop(0.0, 0.0)

    def extra_services(self) -> dict[str, Any]:
        if not self.test_services:
            return {}
        return {"kidnap": self._kidnap}

    def _kidnap(self, request: dict[str, Any]) -> dict[str, Any]:
        """Tests only (``eva sim --test-services``): move the true robot."""
        pose = request.get("pose")
        if not isinstance(pose, list) or len(pose) not in (2, 3):
            raise ValueError("'pose' must be [x, y] or [x, y, yaw]")
        self.sim.kidnap((float(pose[0]), float(pose[1]), float(pose[2]) if len(pose) > 2 else 0.0))
        return {"ok": True}

    def close(self) -> None:
        self.write_truth()

    def write_truth(self) -> None:
        if self.truth_path is not None:
            self.truth_path.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.truth_path.with_suffix(".tmp")
            tmp.write_text(json.dumps(self.sim.truth_record()))
            tmp.replace(self.truth_path)


def _scan_of(message: dict[str, Any]) -> Scan:
    return Scan(
        t=message["t"],
        angle_min=message["angle_min"],
        angle_increment=message["angle_increment"],
        range_min=message["range_min"],
        range_max=message["range_max"],
        ranges=np.asarray(message["ranges"], dtype=float),
        pose=tuple(message["pose"]),
        pose_std=float(message.get("pose_std", 0.0)),
        angular_speed=float(message.get("angular_speed", 0.0)),
    )
