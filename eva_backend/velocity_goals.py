"""Closed-loop motion goals for drivers that only take velocity commands.

``rotate``, ``circle`` and ``recovery`` (spin, back_up, wait, clear_costmap) run in the
server: each poll reads the driver's estimated pose, computes the next command with the
same controllers the simulator uses (``sim_backend.activities``, ``sim_backend.navigation``)
on the robot's costmap, and sends it with ``Driver.set_velocity``. Nothing here is
open-loop: a robot that does not turn does not finish a rotation, and the circle checks
the footprint ahead on every poll.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import TYPE_CHECKING, Any

from eva_backend.driver import MotionGoal
from eva_backend.messages import ABORTED, EXECUTING, SUCCEEDED, Progress, Reason
from eva_missions.robot import WAFFLE_PI

if TYPE_CHECKING:
    from eva_backend.server import BackendServer


class _Context:
    """What the simulator's activities read from a Simulation, taken from a driver."""

    def __init__(self, server: BackendServer) -> None:
        self._server = server
        self.spec = getattr(server.driver, "spec", WAFFLE_PI)
        self.navigator = SimpleNamespace(costmap=server.costmap())

    @property
    def estimated_pose(self) -> tuple[float, float, float]:
        return self._server.driver.pose().xyyaw

    @property
    def t(self) -> float:
        return self._server.driver.now()


class VelocityGoal(MotionGoal):
    """Runs one ``sim_backend.activities`` activity on a velocity-commanded driver."""

    def __init__(self, server: BackendServer, activity: Any) -> None:
        self._server = server
        self._ctx = _Context(server)
        self._activity = activity
        self._last_t = server.driver.now()

    def start(self) -> str | None:
        reason: str | None = self._activity.start(self._ctx)
        return reason

    def poll(self) -> Progress:
        now = self._server.driver.now()
        dt, self._last_t = max(now - self._last_t, 0.0), now
        if dt <= 0.0:
            return Progress(EXECUTING, {})
        step = self._activity.step(self._ctx, dt)
        if step.status == EXECUTING:
            self._server.driver.set_velocity(*step.cmd)
        else:
            self._server.driver.stop()
        return Progress(step.status, step.feedback.copy(), step.result.copy())

    def cancel(self) -> None:
        self._server.driver.stop()


class RecoveryGoal(MotionGoal):
    """A recovery behaviour (``sim_backend.navigation.Behaviour``) on velocity commands."""

    def __init__(self, server: BackendServer, kind: str) -> None:
        from sim_backend.navigation import Behaviour, NavParams

        self._server = server
        driver = server.driver
        self._behaviour = Behaviour(
            kind,
            driver.pose().xyyaw,
            driver.now(),
            server.costmap(),
            getattr(driver, "nav_params", None) or NavParams(),
        )
        self._kind = kind
        self._last_t = driver.now()

    def poll(self) -> Progress:
        driver = self._server.driver
        now = driver.now()
        dt, self._last_t = max(now - self._last_t, 0.0), now
        cmd, outcome = self._behaviour.step(driver.pose().xyyaw, now, dt)
        if outcome is None:
            driver.set_velocity(*cmd)
            return Progress(EXECUTING, {"phase": self._kind})
        driver.stop()
        if outcome == "succeeded":
            return Progress(SUCCEEDED, {}, {"kind": self._kind})
        return Progress(ABORTED, {}, {"reason": self._behaviour.reason or Reason.BLOCKED})

    def cancel(self) -> None:
        self._server.driver.stop()


def velocity_goal(server: BackendServer, action: str, goal: dict[str, Any]) -> MotionGoal | str:
    """A runner for ``action`` on a velocity-only driver, or a rejection reason."""
    from sim_backend.activities import Circle, Rotate
    from sim_backend.navigation import RECOVERY_KINDS

    if action == "recovery":
        kind = goal.get("kind")
        if kind not in RECOVERY_KINDS:
            return Reason.INVALID_GOAL
        return RecoveryGoal(server, str(kind))
    activity = {"rotate": Rotate, "circle": Circle}[action](goal)
    runner = VelocityGoal(server, activity)
    reason = runner.start()
    return reason if reason is not None else runner
