"""The navigation action on the backend side: costmap, planner, controller, recoveries.

The simulator drives one :class:`Navigator` per robot: ``update_scan`` with every LiDAR
scan, ``start`` for a goal, ``step`` once per sim step, ``cancel`` to stop. Poses are
the robot's *estimated* pose (x, y, yaw); the navigator never sees ground truth.

Navigation (``start``):
    * The goal is checked against the static map (``invalid_goal``) and planned on the
      full costmap. When only the dynamic layer blocks it, the goal is accepted and the
      recovery rounds start at once (the obstacle may be gone); when even the static map
      has no route, ``start`` answers ``unreachable``.
    * ``step`` follows the path with the regulated pure pursuit controller. Within
      ``tolerance`` of the goal it stops; with a goal yaw it then rotates in place to
      within ``yaw_tolerance``, and succeeds.
    * Replanning: at once when a lethal cell appears on the path ahead, and every
      ``replan_period`` seconds when the costmap changed or the robot left the path.
    * Progress: no 0.1 m of travel in ``progress_timeout`` seconds, or a path blocked with
      no other plan, starts a recovery round, Nav2-like: clear costmap, spin, wait, back
      up, in turn, then replan. After ``max_recoveries`` rounds the goal fails with
      ``blocked``, or ``unreachable`` when the last planning attempt found no path.

A recovery can also run on its own (``recovery``), as an action ``step`` drives until
it succeeds or fails.

``NavStep.status`` is ``running``, ``succeeded``, ``failed`` or ``canceled`` (``idle``
before the first goal); ``phase`` is ``driving``, ``rotating`` (turning in place, on the
way or at the goal), ``recovery``, or ``idle`` when nothing runs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from eva_backend.messages import Reason
from eva_missions.geometry import wrap_angle
from eva_missions.gridmap import GridMap
from eva_missions.robot import WAFFLE_PI, RobotSpec
from sim_backend.controller import ControllerParams, PurePursuit
from sim_backend.costmap import Costmap
from sim_backend.planner import PlannerParams, check_goal, path_cost, plan
from sim_backend.scan_motion import ScanMotion

Pose = Sequence[float]
RECOVERY_KINDS = ("clear_costmap", "spin", "wait", "back_up")


@dataclass(frozen=True)
class NavParams:
    """Navigator settings; distances in m, angles in rad, times in sim seconds."""

    yaw_tolerance: float = 0.1
    replan_period: float = 1.0
    # A periodic replan of a long path replans only its first ``splice_ahead`` metres
    # and keeps the rest (far parts change little in a second; on a 50 m map a whole
    # plan each second would cost more than the simulation). Blocked: a whole plan.
    splice_ahead: float = 6.0
    replan_off_path: float = 0.25  # replan (at the period) when this far from the path
    blocked_replan_interval: float = 0.2  # at most this often when the path is blocked
    switch_margin: float = 0.1  # a periodic replan must be this much cheaper to be used
    progress_distance: float = 0.1
    progress_timeout: float = 10.0
    max_recoveries: int = 6
    recovery_sequence: tuple[str, ...] = RECOVERY_KINDS
    spin_angle: float = math.pi / 2
    spin_speed: float = 1.0
    wait_duration: float = 5.0
    backup_distance: float = 0.2
    backup_speed: float = 0.1
    recovery_timeout: float = 15.0
    inflation_radius: float = 0.5
    cost_scaling: float = 10.0
    controller: ControllerParams = field(default_factory=ControllerParams)
    planner: PlannerParams = field(default_factory=PlannerParams)


@dataclass(frozen=True)
class NavStep:
    """One step's result: the velocity command and where the action stands."""

    cmd: tuple[float, float]
    status: str
    reason: str | None
    distance_remaining: float
    recoveries: int
    phase: str


class Behaviour:
    """A recovery behaviour in progress; ``step`` returns a command and an outcome.

    The outcome is None while running, then ``"succeeded"`` or ``"failed"`` (reason in
    ``reason``). Spin and back-up check the footprint ahead of the motion and stop
    (failed, ``collision_ahead``) rather than hit anything.
    """

    def __init__(
        self, kind: str, pose: Pose, t: float | None, costmap: Costmap, params: NavParams
    ) -> None:
        if kind not in RECOVERY_KINDS:
            raise ValueError(f"unknown recovery {kind!r}; one of {RECOVERY_KINDS}")
        self.kind = kind
        self.costmap = costmap
        self.params = params
        self.t0 = t  # None: begins at the first step
        self.start_xy = (float(pose[0]), float(pose[1]))
        self.last_yaw = float(pose[2])
        self.turned = 0.0
        self.reason: str | None = None
        if kind == "clear_costmap":
            costmap.clear_dynamic()

    def step(self, pose: Pose, t: float, dt: float) -> tuple[tuple[float, float], str | None]:
        if self.t0 is None:
            self.t0 = t
        if t - self.t0 > self.params.recovery_timeout:
            return self._fail(Reason.TIMEOUT)
        if self.kind == "clear_costmap":
            return (0.0, 0.0), "succeeded"
        if self.kind == "wait":
            done = t - self.t0 >= self.params.wait_duration
            return (0.0, 0.0), "succeeded" if done else None
        if self.kind == "spin":
            return self._spin(pose, dt)
        return self._back_up(pose)

    def _spin(self, pose: Pose, dt: float) -> tuple[tuple[float, float], str | None]:
        self.turned += abs(wrap_angle(pose[2] - self.last_yaw))
        self.last_yaw = float(pose[2])
        left = self.params.spin_angle - self.turned
        if left <= 0.02:
            return (0.0, 0.0), "succeeded"
        w = min(self.params.spin_speed, left / dt if dt > 0 else left)
        sweep = pose[2] + np.linspace(0.0, 0.4, 5)[1:]
        poses = np.column_stack([np.full(4, pose[0]), np.full(4, pose[1]), sweep])
        if self.costmap.footprints_collide(poses).any():
            return self._fail(Reason.COLLISION_AHEAD)
        return (0.0, w), None

    def _back_up(self, pose: Pose) -> tuple[tuple[float, float], str | None]:
        moved = math.hypot(pose[0] - self.start_xy[0], pose[1] - self.start_xy[1])
        if moved >= self.params.backup_distance:
            return (0.0, 0.0), "succeeded"
        back = -np.linspace(0.0, 0.1, 5)[1:]
        poses = np.column_stack(
            [
                pose[0] + back * math.cos(pose[2]),
                pose[1] + back * math.sin(pose[2]),
                np.full(4, pose[2]),
            ]
        )
        if self.costmap.footprints_collide(poses).any():
            return self._fail(Reason.COLLISION_AHEAD)
        return (-self.params.backup_speed, 0.0), None

    def _fail(self, reason: str) -> tuple[tuple[float, float], str]:
        self.reason = reason
        return (0.0, 0.0), "failed"


class Navigator:
    """The navigation action (see the module docstring)."""

    def __init__(
        self, static_map: GridMap, robot: RobotSpec = WAFFLE_PI, params: NavParams | None = None
    ) -> None:
        self.params = params or NavParams()
        self.robot = robot
        self.costmap = Costmap(
            static_map, robot, self.params.inflation_radius, self.params.cost_scaling
        )
        self.controller = PurePursuit(self.costmap, robot, self.params.controller)
        self.path: np.ndarray | None = None
        self._mode = "idle"  # idle | navigate | recovery (a stand-alone recovery action)
        self._phase = "idle"
        self._status = "idle"
        self._reason: str | None = None
        self._goal: tuple[float, float, float | None] = (0.0, 0.0, None)
        self._tolerance = 0.1
        self._recoveries = 0
        self._behaviour: Behaviour | None = None
        self._plan_t = -math.inf
        self._plan_revision = -1
        self._plan_failed = False
        self._progress: tuple[float, float, float] | None = None  # x, y, t of last progress
        self._aligning = False  # at the goal, turning to its yaw
        self._goal_dist = math.inf  # distance to the goal at the last drive step

    # -- the interface the simulator drives ----------------------------------------------
    @property
    def active(self) -> bool:
        return self._mode != "idle"

    def update_scan(
        self,
        pose: Pose,
        ranges: np.ndarray,
        angle_min: float,
        angle_increment: float,
        range_max: float,
        motion: ScanMotion | None = None,
    ) -> None:
        """Feed one LiDAR scan stamped at ``pose`` into the costmap's obstacle layer
        (de-skewed with ``motion``)."""
        self.costmap.update_from_scan(pose, ranges, angle_min, angle_increment, range_max, motion)

    def start(
        self, goal: tuple[float, float, float | None], tolerance: float, pose: Pose
    ) -> str | None:
        """Begin navigating to ``goal`` (x, y, yaw or None); None, or why it is refused."""
        self._reset()
        gx, gy = float(goal[0]), float(goal[1])
        yaw = None if len(goal) < 3 or goal[2] is None else float(goal[2])
        self._goal, self._tolerance = (gx, gy, yaw), max(float(tolerance), 1e-3)
        problem = check_goal(self.costmap, (gx, gy), yaw)
        if problem is not None:  # a Rejection: "invalid_goal" with why, in words
            return self._refuse(problem)
        path = self._plan(pose)
        if (
            path is None
            and plan(self.costmap, _xy(pose), (gx, gy), self.params.planner, dynamic=False) is None
        ):
            return self._refuse("unreachable")
        self._mode, self._status = "navigate", "running"
        if path is None:  # only the dynamic layer blocks it: recover, then retry
            self._begin_recovery(pose, None, timed=False)
        else:
            self._follow(path)
        return None

    def step(self, pose: Pose, t: float, dt: float) -> NavStep:
        """Advance the running action by one step of ``dt`` seconds at sim time ``t``."""
        if self._mode == "recovery":
            return self._step_recovery_action(pose, t, dt)
        if self._mode != "navigate":
            return self._report((0.0, 0.0), pose)
        if self._progress is None:
            self._progress = (float(pose[0]), float(pose[1]), t)
        if self._phase == "recovery":
            return self._report(self._step_nav_recovery(pose, t, dt), pose)
        if self._aligning and self._at_goal(pose):
            if self._no_progress(pose, t):  # a turn that cannot finish
                return self._report(self._begin_recovery(pose, t, timed=True), pose)
            return self._report(self._step_goal_yaw(pose, dt), pose)
        return self._report(self._step_drive(pose, t, dt), pose)

    def cancel(self) -> None:
        """Stop at once: the next ``step`` returns a zero command and ``cancelled``."""
        self._reset()
        self._status = "canceled"

    def recovery(self, kind: str, pose: Pose, t: float) -> None:
        """Run one recovery behaviour as an action (preempts navigation)."""
        behaviour = Behaviour(kind, pose, t, self.costmap, self.params)
        self._reset()
        self._mode, self._status, self._phase = "recovery", "running", "recovery"
        self._behaviour = behaviour

    # -- navigation phases ---------------------------------------------------------------
    def _step_drive(self, pose: Pose, t: float, dt: float) -> tuple[float, float]:
        if self._arrived(pose):
            if self._goal[2] is None:
                return self._succeed()
            self._phase, self._aligning = "rotating", True
            return self._step_goal_yaw(pose, dt)
        if not self._maybe_replan(pose, t):
            return self._begin_recovery(pose, t, timed=False)
        if self._no_progress(pose, t):
            return self._begin_recovery(pose, t, timed=True)
        self._aligning = False
        cmd = self.controller.compute(pose, dt)
        self._phase = "rotating" if cmd.mode == "rotate" else "driving"
        return (cmd.v, cmd.w)

    def _step_goal_yaw(self, pose: Pose, dt: float) -> tuple[float, float]:
        """Turn to the goal yaw; aim at half the tolerance so noise cannot undo it."""
        yaw = self._goal[2]
        assert yaw is not None
        err = abs(wrap_angle(yaw - pose[2]))
        if err <= 0.5 * self.params.yaw_tolerance:
            return self._succeed()
        cmd = self.controller.rotate_to(pose, yaw, dt)
        if cmd.mode == "blocked" and err <= self.params.yaw_tolerance:
            return self._succeed()
        return (cmd.v, cmd.w)

    def _step_nav_recovery(self, pose: Pose, t: float, dt: float) -> tuple[float, float]:
        assert self._behaviour is not None
        cmd, outcome = self._behaviour.step(pose, t, dt)
        if outcome is None:
            return cmd
        self._behaviour = None
        path = self._plan(pose)
        if path is None:
            return self._begin_recovery(pose, t, timed=False)
        self._follow(path)
        self._progress = (float(pose[0]), float(pose[1]), t)
        return (0.0, 0.0)

    def _step_recovery_action(self, pose: Pose, t: float, dt: float) -> NavStep:
        assert self._behaviour is not None
        cmd, outcome = self._behaviour.step(pose, t, dt)
        if outcome is not None:
            self._reason = self._behaviour.reason
            self._status = outcome
            self._mode, self._phase, self._behaviour = "idle", "idle", None
            cmd = (0.0, 0.0)
        return NavStep(cmd, self._status, self._reason, 0.0, self._recoveries, self._phase)

    # -- planning, progress, recovery rounds ----------------------------------------------
    def _plan(self, pose: Pose) -> np.ndarray | None:
        path = plan(self.costmap, _xy(pose), self._goal[:2], self.params.planner)
        self._plan_failed = path is None
        self._plan_revision = self.costmap.revision
        return path

    def _follow(self, path: np.ndarray) -> None:
        self.path = path
        self.controller.set_path(path)
        self._phase = "driving"

    def _maybe_replan(self, pose: Pose, t: float) -> bool:
        """Replan when due; False when the path is blocked and no new one exists.

        A blocked path is replaced by any new plan. A periodic replan is adopted only
        when clearly cheaper than the rest of the current path (or the robot has left
        it), so that the robot does not swing between two near-equal ways round an
        obstacle.
        """
        since = t - self._plan_t
        blocked = since >= self.params.blocked_replan_interval and self.controller.blocked_ahead(
            pose
        )
        off_path = self.controller.lateral_error(pose) > self.params.replan_off_path
        due = since >= self.params.replan_period and (
            self.costmap.revision != self._plan_revision or off_path
        )
        if not (blocked or due):
            return True
        self._plan_t = t
        path = self._spliced_plan(pose) if not (blocked or off_path) else None
        if path is None:
            path = self._plan(pose)
        if path is None:
            return not blocked
        if blocked or off_path or self._worth_switching(pose, path):
            self._follow(path)
        return True

    def _spliced_plan(self, pose: Pose) -> np.ndarray | None:
        """A new first ``splice_ahead`` m of the current path joined to its rest, or None
        when the rest is short (a whole plan is cheap then) or the part cannot be planned."""
        rest = self.controller.remaining_path(pose)
        if len(rest) < 2:
            return None
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(rest, axis=0).T))])
        if arc[-1] <= 2.0 * self.params.splice_ahead:
            return None
        k = int(np.searchsorted(arc, self.params.splice_ahead))
        head = plan(self.costmap, _xy(pose), tuple(rest[k]), self.params.planner)
        if head is None:
            return None
        self._plan_failed = False
        self._plan_revision = self.costmap.revision
        return np.vstack([head, rest[k + 1 :]])

    def _worth_switching(self, pose: Pose, path: np.ndarray) -> bool:
        weight = self.params.planner.cost_weight
        old = path_cost(self.costmap, self.controller.remaining_path(pose), weight)
        new = path_cost(self.costmap, path, weight)
        return new < (1.0 - self.params.switch_margin) * old

    def _no_progress(self, pose: Pose, t: float) -> bool:
        assert self._progress is not None
        x0, y0, t0 = self._progress
        if math.hypot(pose[0] - x0, pose[1] - y0) >= self.params.progress_distance:
            self._progress = (float(pose[0]), float(pose[1]), t)
            return False
        return t - t0 > self.params.progress_timeout

    def _begin_recovery(self, pose: Pose, t: float | None, timed: bool) -> tuple[float, float]:
        """Start the next recovery round, or fail the goal when they are used up."""
        if self._recoveries >= self.params.max_recoveries:
            reason = Reason.UNREACHABLE if self._plan_failed and not timed else Reason.BLOCKED
            return self._fail(reason)
        seq = self.params.recovery_sequence
        kind = seq[self._recoveries % len(seq)]
        self._recoveries += 1
        self._behaviour = Behaviour(kind, pose, t, self.costmap, self.params)
        self._phase = "recovery"
        self.controller.reset()
        return (0.0, 0.0)

    # -- outcomes ------------------------------------------------------------------------
    def _at_goal(self, pose: Pose) -> bool:
        return math.hypot(pose[0] - self._goal[0], pose[1] - self._goal[1]) <= self._tolerance

    def _arrived(self, pose: Pose) -> bool:
        """Within tolerance and either well inside it or no longer getting closer.

        Stopping at the first pose inside the tolerance would leave the robot on its
        edge; going on to the closest approach costs a fraction of a second.
        """
        d = math.hypot(pose[0] - self._goal[0], pose[1] - self._goal[1])
        last, self._goal_dist = self._goal_dist, d
        return d <= self._tolerance and (d <= 0.4 * self._tolerance or d >= last)

    def _succeed(self) -> tuple[float, float]:
        self._mode, self._status, self._phase = "idle", "succeeded", "idle"
        return (0.0, 0.0)

    def _fail(self, reason: str) -> tuple[float, float]:
        self._mode, self._status, self._phase, self._reason = "idle", "failed", "idle", reason
        self._behaviour = None
        return (0.0, 0.0)

    def _refuse(self, reason: str) -> str:
        self._fail(reason)
        return reason

    def _reset(self) -> None:
        self._mode, self._phase, self._status, self._reason = "idle", "idle", "idle", None
        self._behaviour = None
        self._recoveries = 0
        self._plan_t = -math.inf
        self._plan_failed = False
        self._progress = None
        self._aligning = False
        self._goal_dist = math.inf
        self.path = None
        self.controller.set_path(np.zeros((0, 2)))
        self.controller.reset()

    def _report(self, cmd: tuple[float, float], pose: Pose) -> NavStep:
        return NavStep(
            (float(cmd[0]), float(cmd[1])),
            self._status,
            self._reason,
            self._remaining(pose),
            self._recoveries,
            self._phase,
        )

    def _remaining(self, pose: Pose) -> float:
        following = self._phase in ("driving", "rotating") and self.path is not None
        if self._mode == "navigate" and following and not self._aligning:
            return self.controller.remaining(pose)
        return math.hypot(pose[0] - self._goal[0], pose[1] - self._goal[1])


def _xy(pose: Pose) -> tuple[float, float]:
    return (float(pose[0]), float(pose[1]))
