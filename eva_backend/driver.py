"""The interface a robot implements: :class:`Driver`, and :class:`MotionGoal` for its goals.

A driver adapts one robot (the simulator, a ROS 1 stack, ...) to Eva. It only reports
what the robot knows and does what it is told; the server of :mod:`eva_backend.server`
owns everything else: liveliness, request dispatch, the goal table with preemption and
result retention, the snapshot, the clock, the teleop dead-man, the executive dead-man,
``world_info`` with the map on the wire, ``view_poses`` and the perception service.

Threading: the server calls every method from its one loop thread. A driver whose
middleware calls back on other threads (rospy) keeps what they deliver behind a lock and
hands it over in :meth:`Driver.take_scans` / :meth:`Driver.take_site_readings`.

Capabilities: a driver declares what it has in :attr:`Driver.capabilities`; anything
not declared is answered with reason ``unsupported`` and never waited for. Names:

``navigate``, ``rotate``, ``recovery``, ``dock``, ``circle``
    motion goals the driver runs itself (:meth:`Driver.start_goal`);
``velocity``
    :meth:`Driver.set_velocity`; with it the server runs ``rotate``, ``circle`` and
    ``recovery`` (spin, back_up, wait) closed loop for drivers that lack them natively,
    and teleop;
``scan``, ``camera/rgb``, ``camera/ir``, ``gas``, ``battery``
    sensors;
``lockstep``
    :meth:`Driver.advance` simulates time on request (simulators only);
``plan``
    :meth:`Driver.plan_length` answers ``srv/plan``: the length of the path the robot's
    planner would take to a point (a fleet dispatcher's cost). Without it the service
    answers ``reason: unsupported``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any

from eva_backend.messages import (
    BatteryState,
    Frame,
    GasReading,
    Localisation,
    PlanLength,
    Pose,
    Progress,
    RobotInfo,
    Scan,
    SiteGas,
    Twist,
)
from eva_missions import protocol

if TYPE_CHECKING:
    from eva_missions.gridmap import GridMap

MOTION_ACTIONS = protocol.ACTIONS  # navigate, rotate, recovery, dock, circle
SENSORS = ("scan", "camera/rgb", "camera/ir", "gas", "battery")
CAPABILITIES = (*MOTION_ACTIONS, "velocity", *SENSORS, "lockstep", "plan")


class Unsupported(Exception):
    """The robot lacks what was asked; the message names the missing thing (a topic...)."""


class Rejection(str):
    """A rejection reason (one of :class:`~eva_backend.messages.Reason`) that also says
    why in words; :meth:`Driver.start_goal` may return one instead of a bare reason, and
    the ``send_goal`` reply then carries ``message``."""

    message: str

    def __new__(cls, reason: str, message: str) -> Rejection:
        obj = super().__new__(cls, reason)
        obj.message = message
        return obj


class MotionGoal(ABC):
    """A goal a driver runs natively (navigate through move_base, the simulator's dock)."""

    @abstractmethod
    def poll(self) -> Progress:
        """The goal's state now; called once per server loop. Must not block. A driver
        that can read its planner's path may put it under ``feedback["plan"]`` (points
        ``[x, y]``, a list or an array; the same object while the plan is unchanged):
        the SDK decimates it and serves it (:mod:`eva_backend.plans`)."""

    @abstractmethod
    def cancel(self) -> None:
        """Stop the motion at once (the robot halts); later polls may say anything."""


class Driver(ABC):
    """One robot. Subclasses implement the abstract methods and those of their
    capabilities; the defaults say "not available"."""

    # (a class attribute; a driver may set its own per instance, as the simulator's does)
    capabilities: frozenset[str] = frozenset()
    # What the executive dead-man does when the owning executive disappears: ``stop``
    # (cancel its goals, the robot halts) or ``finish_goal`` (let the running goal end).
    deadman_policy: str = "stop"

    # -- time -------------------------------------------------------------------------
    @abstractmethod
    def now(self) -> float:
        """Backend time (s): simulated time, or the robot's clock."""

    def advance(self, dt: float) -> None:  # noqa: B027 - optional hook
        """Let ``dt`` seconds pass. A simulator simulates them (the server calls this
        with each lockstep request, and every ``dt`` of wall time / speed when free);
        a real robot's time passes by itself and it does nothing."""

    def settle(self) -> None:  # noqa: B027 - optional hook
        """Finish work that :meth:`advance` may leave for later because no state the
        server reads depends on it (the simulator's costmap update from its last scan).
        A lockstep server calls this right after answering ``srv/step``, so that the
        work runs while the executive ticks; a driver must still give the same results
        when it is never called. Default: nothing."""

    # -- state ------------------------------------------------------------------------
    @abstractmethod
    def pose(self) -> Pose:
        """The estimated pose in the map frame (never the ground truth)."""

    @abstractmethod
    def grid_map(self) -> GridMap:
        """The map the robot localises and plans on."""

    @abstractmethod
    def info(self) -> RobotInfo:
        """Name of the site/world, start, dock, mounted detectors."""

    def velocity(self) -> Twist:
        return Twist()

    def localisation(self) -> Localisation:
        return Localisation(spread=self.pose().std)

    def battery(self) -> BatteryState | None:
        return None

    def gas(self) -> GasReading | None:
        return None

    def take_scans(self) -> list[Scan]:
        """Scans taken since the last call, oldest first."""
        return []

    def take_site_readings(self) -> list[SiteGas]:
        """Readings of the platform's mounted detectors since the last call (if the
        driver relays them)."""
        return []

    def camera(self, kind: str) -> Frame:
        """A frame of ``rgb`` or ``ir``; raise :class:`Unsupported` when there is none."""
        raise Unsupported(f"camera/{kind}: this robot has no such camera")

    def costmap(self) -> Any | None:
        """The navigation costmap (``sim_backend.costmap.Costmap``), when the driver
        keeps one; else the server keeps its own from the map and the scans."""
        return None

    def plan_length(self, goal: tuple[float, float]) -> PlanLength:
        """Plan from the estimated pose to ``goal`` (x, y) on the robot's map and costmap
        without moving (``plan`` capability); must not block for long (the server's loop
        waits on it). The default: the robot cannot say."""
        raise Unsupported("plan: this robot's planner cannot be asked for a path length")

    # -- commands ---------------------------------------------------------------------
    def start_goal(self, action: str, goal: dict[str, Any]) -> MotionGoal | str:
        """Start a native motion goal: a handle, or a rejection reason. The server has
        already stopped any previous motion goal."""
        return "unsupported"

    def set_velocity(self, linear: float, angular: float) -> None:
        """Command a body velocity until the next command (``velocity`` capability)."""
        raise Unsupported("cmd_vel: this robot takes no velocity commands")

    def stop(self) -> None:
        """Halt: zero velocity. Called on cancel, preemption, dead-man and shutdown."""
        if "velocity" in self.capabilities:
            self.set_velocity(0.0, 0.0)

    def set_teleop(self, active: bool) -> None:  # noqa: B027 - optional hook
        """The operator took over (``True``) or handed back; for drivers that show it."""

    def extra_services(self) -> dict[str, Any]:
        """Driver-specific services ``{name: handler(request) -> reply dict}``, served
        under ``srv/<name>`` (the simulator's ``kidnap`` in tests)."""
        return {}

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release the robot (the server stops it first)."""
