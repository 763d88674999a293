"""The executive's view of a robot backend: state snapshots, actions and services.

Every tick the executive calls ``advance(dt)``. Against a lockstep backend this asks the
backend to simulate ``dt`` seconds and answer with the state at the end of it, so runs
are deterministic; against a free-running backend (a real robot, or a simulator at a
speed factor) it waits on the backend's clock until ``dt`` has passed and then fetches
the state. Skills read the latest snapshot and never wait on the wall clock.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable
from typing import Any, TypeVar, cast

import zenoh

from eva_missions import protocol
from eva_missions.protocol import GoalState, Keys, Snapshot, WorldInfo
from eva_missions.transport.clock_watch import ClockWatch
from eva_missions.transport.errors import BackendLost, BackendMissing, CallTimeout
from eva_missions.transport.liveliness import LivelinessWatch
from eva_missions.transport.rpc import RpcClient, lockstep_spin_s

_T = TypeVar("_T")


class Rejected(str):
    """A goal's rejection reason; ``message`` is the backend's words for why ("" if none)."""

    message: str

    def __new__(cls, reason: str, message: object = None) -> Rejected:
        obj = super().__new__(cls, reason)
        obj.message = " ".join(str(message).split())[:300] if message else ""
        return obj


# A hung backend must be noticed within 1.5 s. Its liveliness token goes when Zenoh's 1 s
# link lease expires; before that, a stopped clock or a state/step call over budget
# counts too.
CLOCK_STALL_S = 1.25  # wall seconds without a clock tick: the backend is hung
TICK_BUDGET_S = 1.4  # wall seconds a state or step call may take
POLL_S = 0.05  # how often a lost link is tried again within the reconnect grace
# Services that compute (the detector's snapshot, planning to every view pose) get more
# than the default call budget on a loaded machine (a loaded run's ROS 1 bridge took over
# 4 s for one perception call); a hung backend is still noticed by the ticks in 1.5 s.
SLOW_SERVICES_S = {"perception": 10.0, "view_poses": 10.0}
SEND_GOAL_S = 4.0  # a navigate goal is planned before it is accepted
SETTLE_S = 2.0  # a backend's keys reach us at most this long after its token
GONE_POLL_S = 0.1  # how often connect asks whether the backend can still come
DUPLICATE_GOAL = "duplicate_goal"  # send_goal's reason for a goal id it knows (protocol.md)
PLAN_S = 2.0  # srv/plan: one plan on the robot's costmap (tens of ms on vg12)


class Backend:
    def __init__(
        self,
        session: zenoh.Session,
        robot: str = protocol.DEFAULT_ROBOT,
        call_timeout_s: float = 2.0,
        reconnect_s: float = 0.0,
        on_link: Callable[[str, dict[str, Any]], None] | None = None,
    ) -> None:
        """``reconnect_s``: when the backend's liveliness goes, wait this long (wall) for
        it to come back before the loss is final (0: fail at once). ``on_link(event,
        detail)`` hears ``link_lost`` and ``link_restored``."""
        self.session = session
        self.keys = Keys(robot)
        self.rpc = RpcClient(session, call_timeout_s)
        self._spin_s: float | None = None  # lockstep's poll (read at the first step)
        self.reconnect_s = max(0.0, float(reconnect_s))
        self.on_link = on_link
        # A liveliness change wakes a wait on the clock, which otherwise sleeps until
        # its time comes (ClockWatch).
        self._clock = ClockWatch()
        self.liveliness = LivelinessWatch(session, self.keys.alive, self._clock.nudge)
        self.snapshot: Snapshot = {}
        self.lockstep = False
        self.info: WorldInfo = {}
        self._clock_sub: zenoh.Subscriber[None] | None = None
        self._goal_ids = itertools.count(1)
        self.goals_sent = 0  # send_goal calls so far: a halt's watch sees a new order
        # goal ids are unique across executives: this session's zenoh id names them
        self._session_tag = str(session.info.zid())[:8]
        # The backend's executive dead-man: goals and requests name this owner, whose
        # liveliness token goes away when this process dies or hangs.
        self.owner = str(session.info.zid())
        self._owner_token: zenoh.LivelinessToken | None = None

    # -- connection -------------------------------------------------------------------
    def connect(self, timeout_s: float = 10.0, gone: Callable[[], bool] | None = None) -> None:
        """Wait for the backend's liveliness token, then read its description; all
        within ``timeout_s``. ``gone``: True once the backend cannot come any more (the
        embedded simulator's process has exited), which ends the wait at once."""
        deadline = time.monotonic() + timeout_s
        slice_s = GONE_POLL_S if gone is not None else timeout_s
        while not self.liveliness.wait_alive(min(slice_s, deadline - time.monotonic())):
            if gone is not None and gone():
                raise BackendLost(f"the backend for robot '{self.keys.robot}' exited")
            if time.monotonic() >= deadline:
                raise BackendLost(
                    f"no backend for robot '{self.keys.robot}' appeared within {timeout_s:g} s"
                )
        if self._owner_token is None:
            self._owner_token = self.session.liveliness().declare_token(
                self.keys.executive_token(self.owner)
            )
        self.info = cast(WorldInfo, self._first_call("world_info", deadline))
        self.lockstep = bool(self.info.get("lockstep", False))
        if not self.lockstep:
            self._clock_sub = self.session.declare_subscriber(
                self.keys.clock,
                lambda s: self._clock.heard(protocol.decode(s.payload.to_bytes())["t"]),
            )
        self.snapshot = _snapshot(self._first_call("state", deadline))

    def _first_call(self, service: str, connect_deadline: float) -> dict[str, Any]:
        """A call right after the backend's token appeared. Its keys may not all be routed
        here yet (a token and a queryable travel as separate declarations, and a router
        between may pass on the token first), and on a loaded machine a link that has
        just come up may lapse and come back: "no backend serves this key" is retried
        until the connect's deadline, and for at least SETTLE_S, before it counts."""
        deadline = max(connect_deadline, time.monotonic() + SETTLE_S)
        while True:
            try:
                return self.call(service)
            except BackendMissing:
                if time.monotonic() >= deadline:
                    raise
                time.sleep(0.05)

    def close(self) -> None:
        if self._clock_sub is not None:
            self._clock_sub.undeclare()
            self._clock_sub = None
        self.liveliness.close()
        if self._owner_token is not None:
            self._owner_token.undeclare()
            self._owner_token = None

    def check_alive(self) -> None:
        """Raise BackendLost once the backend's liveliness is gone (after the reconnect
        grace, when there is one)."""
        watch = self.liveliness
        watch.poll()
        if watch.alive or not watch.seen:
            return
        lost_at = time.monotonic()
        if self.reconnect_s > 0:
            self._link("link_lost", {"grace_s": self.reconnect_s})
            if watch.wait_alive(self.reconnect_s):
                self._link("link_restored", {"after_s": round(time.monotonic() - lost_at, 3)})
                self._clock.forget()
                self.snapshot = _snapshot(self.call("state", {"owner": self.owner}))
                return
        raise BackendLost(f"backend of robot '{self.keys.robot}' is gone (liveliness lost)")

    def _link(self, event: str, detail: dict[str, Any]) -> None:
        if self.on_link is not None:
            self.on_link(event, detail)

    # -- time ---------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.snapshot.get("t", 0.0))

    def advance(self, dt: float) -> Snapshot:
        """Let ``dt`` seconds of backend time pass and refresh the snapshot."""
        self.check_alive()
        try:
            if self.lockstep:
                self.snapshot = self._tick_call("step", {"dt": dt, "owner": self.owner})
                return self.snapshot
            self._wait_clock(self.time + dt)
            self.snapshot = self._tick_call("state", {"owner": self.owner})
        except (BackendMissing, CallTimeout) as exc:
            self._confirm_lost(exc)
        return self.snapshot

    def _tick_call(self, service: str, request: dict[str, Any]) -> Snapshot:
        # A lockstep step is the loop's turn handed over: poll for its answer a moment.
        spin = 0.0
        if service == "step":
            if self._spin_s is None:  # the commands that step checked the setting already
                self._spin_s = lockstep_spin_s()
            spin = self._spin_s
        return _snapshot(self.rpc.call(self.keys.service(service), request, TICK_BUDGET_S, spin))

    def _wait_clock(self, target: float) -> None:
        """Until the backend's clock reads ``target``. Liveliness is consulted whenever it
        changes; a clock silent for CLOCK_STALL_S wall seconds is a hung backend."""
        entered = time.monotonic()
        while True:
            silent_s = time.monotonic() - max(entered, self._clock.heard_at)
            if silent_s > CLOCK_STALL_S:
                raise CallTimeout(
                    f"{self.keys.clock}: the backend clock stopped for {CLOCK_STALL_S:g} s"
                )
            if self._clock.wait_for(target, CLOCK_STALL_S - silent_s):
                return
            self.check_alive()

    def _confirm_lost(self, cause: Exception) -> None:
        """Without state the mission cannot go on: report the loss, whatever its cause.

        A backend that stopped answering is treated like one that is gone, unless its
        liveliness comes back within the reconnect grace."""
        self.check_alive()
        if self.reconnect_s > 0:
            lost_at = time.monotonic()
            self._link("link_lost", {"grace_s": self.reconnect_s, "cause": str(cause)})
            while time.monotonic() - lost_at < self.reconnect_s:
                try:
                    self._clock.forget()
                    self.snapshot = self._tick_call("state", {"owner": self.owner})
                except (BackendMissing, CallTimeout):
                    time.sleep(POLL_S)
                    continue
                self._link("link_restored", {"after_s": round(time.monotonic() - lost_at, 3)})
                return
        raise BackendLost(f"backend of robot '{self.keys.robot}' stopped answering ({cause})")

    # -- services and actions --------------------------------------------------------------
    def _over_link(self, attempt: Callable[[], _T]) -> _T:
        """``attempt()``, a skill's call. With a reconnect grace, "no backend serves this
        key" is tried again until the link is back or the grace is spent, as a tick's
        call is. Such a query got no reply: mostly it reached no backend, but a link
        that lapsed after the request arrived ends it the same way, so what is retried
        must bear being done twice (services read; a goal's id makes its second send a
        ``duplicate_goal``, which :meth:`send_goal` takes as sent). A call that timed
        out is not repeated."""
        try:
            return attempt()
        except BackendMissing as exc:
            if self.reconnect_s <= 0:
                raise
            lost_at = time.monotonic()
            self._link("link_lost", {"grace_s": self.reconnect_s, "cause": str(exc)})
            while True:
                time.sleep(POLL_S)
                try:
                    answer = attempt()
                except BackendMissing:
                    if time.monotonic() - lost_at >= self.reconnect_s:
                        raise
                    continue
                self._link("link_restored", {"after_s": round(time.monotonic() - lost_at, 3)})
                return answer

    def call(
        self, service: str, request: dict[str, Any] | None = None, timeout_s: float | None = None
    ) -> dict[str, Any]:
        if timeout_s is None:
            timeout_s = SLOW_SERVICES_S.get(service)
        try:
            return self._over_link(
                lambda: self.rpc.call(self.keys.service(service), request, timeout_s)
            )
        except CallTimeout:
            self.check_alive()
            raise

    def call_raw(
        self, service: str, request: dict[str, Any] | None = None
    ) -> tuple[bytes, dict[str, Any]]:
        payload = protocol.encode(request or {})
        return self._over_link(lambda: self.rpc.call_raw(self.keys.service(service), payload))

    def send_goal(self, action: str, goal: dict[str, Any]) -> tuple[str, str | None]:
        """Send a goal; return ``(goal_id, rejection reason or None)``."""
        goal_id = f"{action}-{self._session_tag}-{next(self._goal_ids)}"
        self.goals_sent += 1
        request = {"goal_id": goal_id, "goal": goal, "owner": self.owner}
        answer = self._over_link(
            lambda: self.rpc.call(self.keys.action(action, "send_goal"), request, SEND_GOAL_S)
        )
        if answer.get("accepted") or answer.get("reason") == DUPLICATE_GOAL:
            # The id is new and ours alone: the backend knowing it already means an
            # earlier try of this very send reached it, and only its answer was lost on
            # a lapsing link (zenoh then ends the query with no reply, as for no backend).
            return goal_id, None
        return goal_id, Rejected(str(answer.get("reason", "rejected")), answer.get("message"))

    def plan(self, goal: tuple[float, float], timeout_s: float = PLAN_S) -> dict[str, Any]:
        """``srv/plan``: ``{reachable, length, reason?, message?}`` for the path the robot's
        planner would take from its estimated pose to ``goal`` (x, y). A robot without
        the service answers ``reason: "unsupported"``. Transport errors (no backend,
        no answer within ``timeout_s``) raise, as for every call."""
        return self.rpc.call(
            self.keys.service("plan"), {"goal": [float(goal[0]), float(goal[1])]}, timeout_s
        )

    def plan_length(self, goal: tuple[float, float], timeout_s: float = PLAN_S) -> float | None:
        """The planned path length (m) to ``goal``, or None when the robot cannot reach it
        or cannot say (``plan`` gives the reason)."""
        answer = self.plan(goal, timeout_s)
        length = answer.get("length")
        if not answer.get("reachable") or not isinstance(length, (int, float)):
            return None
        return float(length)

    def cancel_goal(self, action: str, goal_id: str) -> None:
        self._over_link(
            lambda: self.rpc.call(self.keys.action(action, "cancel"), {"goal_id": goal_id})
        )

    def goal_status(self, goal_id: str) -> GoalState | None:
        """``{status, feedback, result}`` of a goal as of the latest snapshot."""
        return self.snapshot.get("goals", {}).get(goal_id)

    # -- convenience views of the snapshot ----------------------------------------------------
    @property
    def pose(self) -> tuple[float, float, float]:
        pose = self.snapshot.get("pose")
        if pose is None:
            return (0.0, 0.0, 0.0)
        return (float(pose.get("x", 0.0)), float(pose.get("y", 0.0)), float(pose.get("yaw", 0.0)))


def _snapshot(message: dict[str, Any]) -> Snapshot:
    """A decoded ``state`` / ``step`` answer: the backend sends a snapshot (the
    conformance suite pins its shape); readers take each key with a default."""
    return cast(Snapshot, message)
