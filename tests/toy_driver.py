"""A point robot on the backend SDK in a 6 m x 6 m room, with a driver fault to choose.

``python tests/toy_driver.py ENDPOINT`` serves it in lockstep; ``TOY_FAULT`` in the
environment picks the fault (``tests/test_sdk_driver_faults.py``): ``poll_raises``,
``poll_dict`` (poll returns a dict, not a Progress), ``sensors`` (``gas()`` raises
Unsupported and ``battery()`` a RuntimeError, as a driver whose topics never came).
"""

from __future__ import annotations

import math
import os
import signal
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run as a plain script

from eva_backend.driver import Driver, MotionGoal, Unsupported  # noqa: E402
from eva_backend.messages import (  # noqa: E402
    EXECUTING,
    SUCCEEDED,
    BatteryState,
    GasReading,
    Pose,
    Progress,
    Reason,
    RobotInfo,
    Twist,
)
from eva_missions.gridmap import FREE, OCCUPIED, GridMap  # noqa: E402

FAULT = os.environ.get("TOY_FAULT", "")
SPEED_M_S = 0.25


class _Drive(MotionGoal):
    """Straight to the goal point at SPEED_M_S."""

    def __init__(self, robot: ToyDriver, x: float, y: float) -> None:
        self.robot, self.x, self.y = robot, x, y

    def poll(self) -> Progress:
        if FAULT == "poll_raises":
            raise RuntimeError("toy: motor controller fault")
        if FAULT == "poll_dict":
            return {"status": EXECUTING}  # type: ignore[return-value]
        left = math.dist((self.robot.x, self.robot.y), (self.x, self.y))
        if left < 0.05:
            self.robot.linear = 0.0
            return Progress(SUCCEEDED, {"distance_remaining": 0.0})
        self.robot.yaw = math.atan2(self.y - self.robot.y, self.x - self.robot.x)
        self.robot.linear = SPEED_M_S
        return Progress(EXECUTING, {"distance_remaining": left})

    def cancel(self) -> None:
        self.robot.linear = 0.0


class ToyDriver(Driver):
    capabilities = frozenset({"navigate", "velocity", "lockstep", "gas", "battery"})

    def __init__(self) -> None:
        grid = np.full((120, 120), FREE, dtype=np.int8)
        grid[0, :] = grid[-1, :] = grid[:, 0] = grid[:, -1] = OCCUPIED
        self.map = GridMap(grid=grid, resolution=0.05, origin=(-3.0, -3.0))
        self.t = self.x = self.y = self.yaw = self.linear = self.angular = 0.0

    def now(self) -> float:
        return self.t

    def advance(self, dt: float) -> None:
        self.yaw += self.angular * dt
        self.x += self.linear * math.cos(self.yaw) * dt
        self.y += self.linear * math.sin(self.yaw) * dt
        self.t = round(self.t + dt, 6)

    def pose(self) -> Pose:
        return Pose(self.t, self.x, self.y, self.yaw)

    def velocity(self) -> Twist:
        return Twist(self.linear, self.angular)

    def gas(self) -> GasReading | None:
        if FAULT == "sensors":
            raise Unsupported("gas: the topic never appeared")
        return GasReading(self.t, 1.0, self.x, self.y)

    def battery(self) -> BatteryState | None:
        if FAULT == "sensors":
            raise RuntimeError("toy: battery driver crashed")
        return BatteryState(self.t, 0.9)

    def grid_map(self) -> GridMap:
        return self.map

    def info(self) -> RobotInfo:
        return RobotInfo(world="toy room", start=(0.0, 0.0, 0.0))

    def start_goal(self, action: str, goal: dict[str, Any]) -> MotionGoal | str:
        point = goal.get("pose") or goal.get("goal")
        if action != "navigate" or not isinstance(point, list) or len(point) < 2:
            return Reason.INVALID_GOAL
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in point[:2]):
            return Reason.INVALID_GOAL
        if not self.map.is_free(float(point[0]), float(point[1])):
            return Reason.INVALID_GOAL
        return _Drive(self, float(point[0]), float(point[1]))

    def set_velocity(self, linear: float, angular: float) -> None:
        self.linear, self.angular = linear, angular

    def stop(self) -> None:
        self.linear = self.angular = 0.0


class ToyHandle:
    """The toy served in a child process, as the conformance suite takes a driver:
    ``EVA_CONFORMANCE_DRIVER=toy_driver:ToyHandle`` (``tests/`` on the path)."""

    robot = "eva"

    def __init__(self, tmp: Path) -> None:
        import subprocess

        from conformance.drivers import Site  # type: ignore[import-not-found]

        from eva_missions.transport.session import free_loopback_endpoint

        self.endpoint = free_loopback_endpoint()
        self.site = Site(
            home=(0.0, 0.0),
            free_spot=(1.5, -1.0),
            in_a_wall=(-2.975, 0.5),
            circle_center=(1.0, 1.0),
        )
        self.process = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), self.endpoint],
            stderr=(tmp / "toy.log").open("w"),
        )

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
        try:
            self.process.wait(10)
        except Exception:  # noqa: BLE001 - a stuck child is killed
            self.process.kill()
            self.process.wait(10)

    def kill(self) -> None:
        self.process.kill()
        self.process.wait(10)


def main() -> None:
    from eva_backend.server import BackendServer
    from eva_missions import protocol
    from eva_missions.transport.session import open_session

    with open_session(listen=[sys.argv[1]]) as session:
        server = BackendServer(ToyDriver(), session, protocol.DEFAULT_ROBOT, None)
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: server.stop())
        server.run()


if __name__ == "__main__":
    main()
