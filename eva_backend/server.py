"""The server half of the protocol, written once for every driver.

:class:`BackendServer` serves one :class:`~eva_backend.driver.Driver` over Zenoh with the
keys of :mod:`eva_missions.protocol` (``docs/protocol.md``). It owns:

* **liveliness** (``backend/alive``) and **dispatch**: zenoh callbacks only enqueue;
  this one thread answers every request and owns the driver;
* the **clock**: lockstep (``speed=None``: time advances only on ``srv/step``, so runs
  are repeatable) or free-running (every ``STEP_S / speed`` wall seconds the driver is
  advanced by ``STEP_S`` and the clock published; a real robot's ``advance`` is a no-op);
* the **goal table** (:mod:`eva_backend.goals`) with preemption and retention, native
  driver goals and the closed-loop velocity goals of :mod:`eva_backend.velocity_goals`;
* the **snapshot**, the publications (pose, odom, scan, gas, battery, site detectors,
  goal results), ``world_info`` with the map on the wire, camera frames, ``view_poses``
  and the perception service (:mod:`eva_backend.perception`);
* the **teleop dead-man** (no ``cmd_vel`` for ``TELEOP_DEADMAN_S`` of backend time: the
  robot stops), the **takeover lease** (no teleop message for ``TAKEOVER_LEASE_S`` wall
  seconds: the takeover ends, as a tool that crashed while holding it cannot end it) and
  the **executive dead-man** (:mod:`eva_backend.deadman`).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

import zenoh

from eva_backend import deadman as deadman_mod
from eva_backend.driver import MOTION_ACTIONS, Driver, Unsupported
from eva_backend.goals import GoalTable
from eva_backend.messages import (
    ABORTED,
    CANCELED,
    GoalRecord,
    MapMessage,
    PlanLength,
    Reason,
    Scan,
)
from eva_missions import protocol
from eva_missions.protocol import Keys, MapWire, Snapshot, WorldInfo
from eva_missions.transport.rpc import (
    Inbox,
    lockstep_spin_s,
    reply,
    reply_bytes,
    reply_error,
    request_of,
)

log = logging.getLogger("eva.backend")
_T = TypeVar("_T")

STEP_S = 0.05  # free-running loop period in backend time
MAX_STEP_REQUEST_S = 10.0
MIN_STEP_REQUEST_S = 0.001  # a shorter step could pass no time at all: a lockstep hang
TELEOP_DEADMAN_S = 0.5
# Teleop tools re-send cmd_vel at 10 Hz while they hold a takeover (eva teleop, the
# console); one silent this long (wall time: operators live in it) has died holding it.
TAKEOVER_LEASE_S = 3.0
POSE_PERIOD_S = 0.05
GAS_PERIOD_S = 0.5
BATTERY_PERIOD_S = 1.0
SERVICES = (
    "state",
    "step",
    "world_info",
    "camera/rgb",
    "camera/ir",
    "perception",
    "view_poses",
    "plan",
)


class BackendServer:
    def __init__(
        self,
        driver: Driver,
        session: zenoh.Session,
        robot: str = protocol.DEFAULT_ROBOT,
        speed: float | None = None,
        executive_lease_s: float = deadman_mod.DEFAULT_LEASE_S,
        inbox: Inbox | None = None,
    ) -> None:
        """``inbox``: where requests queue (default: one of its own). Several servers in
        one process whose clock is external (``sim_backend.fleet``) pass inboxes that
        wake one loop; that loop calls :meth:`start`, :meth:`handle_pending`,
        :meth:`advance` and :meth:`close` instead of :meth:`run`."""
        if speed is None and "lockstep" not in driver.capabilities:
            raise ValueError("this robot runs in real time; lockstep needs a simulator")
        self.driver = driver
        self.session = session
        self.keys = Keys(robot)
        self.speed = speed
        self.inbox = inbox if inbox is not None else Inbox(session)
        self.goals = GoalTable(self._goal_ended)
        self.deadman = deadman_mod.ExecutiveDeadman(
            session, self.keys, lease_s=executive_lease_s, lockstep=speed is None
        )
        self.stop_event = threading.Event()
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._token: Any = None
        self._extra: dict[str, Callable[[dict[str, Any]], dict[str, Any]]] = {}
        self._teleop = False
        self._teleop_cmd_t = -math.inf
        self._teleop_heard = -math.inf  # wall clock of the last teleop message
        self._teleop_cmd = (0.0, 0.0)
        self._teleop_moving = False
        self._last_pub: dict[str, float] = {}
        self._map_wire: MapWire | None = None
        self._perception: Any = None
        self._own_costmap: Any = None
        self._driver_faults: set[tuple[str, str]] = set()  # (where, exception type) logged
        self.events: list[dict[str, Any]] = []  # what the server decided on its own, and why

    # -- set-up -------------------------------------------------------------------------
    def _declare(self) -> None:
        k = self.keys
        self._extra = dict(self.driver.extra_services())
        for name in (*SERVICES, *self._extra):
            self.inbox.serve(f"srv:{name}", k.service(name))
        for action in protocol.ACTIONS:
            for part in ("send_goal", "cancel", "result"):
                self.inbox.serve(f"act:{action}:{part}", k.action(action, part))
        self.inbox.listen("cmd_vel", k.cmd_vel)
        self.inbox.listen("takeover", k.teleop_takeover)
        for name, key in (
            ("pose", k.pose),
            ("odom", k.odom),
            ("scan", k.scan),
            ("gas", k.gas),
            ("battery", k.battery),
            ("clock", k.clock),
            ("result", k.key("action", "status")),
        ):
            self._publishers[name] = self.session.declare_publisher(key)
        self.deadman.start()
        self._token = self.session.liveliness().declare_token(k.alive)

    def close(self) -> None:
        self.inbox.close()
        self.deadman.close()
        try:
            self.goals.end_active(self.driver.now(), CANCELED, Reason.BACKEND_SHUTDOWN)
            self.driver.stop()
        finally:
            for publisher in self._publishers.values():
                publisher.undeclare()
            self._publishers.clear()
            if self._token is not None:
                self._token.undeclare()
                self._token = None
            self.driver.close()

    # -- loop ---------------------------------------------------------------------------
    def start(self) -> None:
        """Declare the keys and the liveliness token: the backend serves from now on."""
        self._declare()
        threading.Thread(target=_warm_up, name="warm-up", daemon=True).start()

    def handle_pending(self) -> bool:
        """Answer every request queued now (an external loop); True if there was any."""
        handled = False
        for item in self.inbox.drain():
            self._handle(*item)
            handled = True
        return handled

    def advance(self, dt: float) -> None:
        """Let ``dt`` of backend time pass as the free-running loop does (an external
        clock: the driver's ``advance`` is called, then goals, dead-men, publications)."""
        self._advance(dt)

    def stop(self) -> None:
        """Make :meth:`run` return now, from any thread or a signal handler (setting
        ``stop_event`` alone ends it within the loop's next wait, up to 0.1 s)."""
        self.stop_event.set()
        self.inbox.wake()

    def run(self) -> None:
        self.start()
        try:
            if self.speed is None:
                self._run_lockstep()
            else:
                self._run_free(self.speed)
        finally:
            self.close()

    def _run_lockstep(self) -> None:
        spin, answered = lockstep_spin_s(), False
        while not self.stop_event.is_set():
            # Right after an answer the executive's next request comes within a tick:
            # poll for it a moment before blocking (eva_missions.transport.rpc,
            # "Spinning"). An idle server blocks at once.
            item = self.inbox.get(0.1, spin_s=spin if answered else 0.0)
            answered = item is not None
            if item is not None:
                self._handle(*item)
            self._watch_executives()

    def _run_free(self, speed: float) -> None:
        period = STEP_S / speed
        next_step = time.monotonic()
        while not self.stop_event.is_set():
            remaining = next_step - time.monotonic()
            item = self.inbox.get(remaining) if remaining > 0 else self.inbox.get(None)
            if item is not None:
                self._handle(*item)
                continue
            if time.monotonic() >= next_step:
                self._advance(STEP_S)
                next_step += period
                if time.monotonic() - next_step > 1.0:  # fell behind: don't try to catch up
                    next_step = time.monotonic()

    def _advance(self, dt: float) -> None:
        """Let ``dt`` of backend time pass (in loop-sized slices), then publish."""
        # Owners lost while this process was stopped (SIGSTOP) are handled before the
        # robot moves again: no stale goal drives on.
        self._watch_executives()
        left = dt
        while left > 1e-9:
            piece = min(STEP_S, left)
            self.driver.advance(piece)
            left -= piece
            self._after_step()
        self._publish_clock()

    def _after_step(self) -> None:
        now = self.driver.now()
        self.goals.poll(now)
        self._teleop_deadman(now)
        self._watch_executives()
        self._guarded("the scans", self._take_scans)
        self._guarded("the publications", lambda: self._publish_periodic(now))

    def _guarded(self, where: str, call: Callable[[], _T]) -> _T | None:
        """``call()``, or None when the driver fails in it: a fault in a publication or a
        sensor must not take the backend down (goals, the dead-man and the other data go
        on). The first fault of each kind is logged with its traceback."""
        try:
            return call()
        except Exception as exc:  # noqa: BLE001 - a driver bug, logged
            kind = (where, type(exc).__name__)
            if kind not in self._driver_faults:
                self._driver_faults.add(kind)
                log.exception("driver fault in %s (logged once; the backend goes on)", where)
            return None

    def _watch_executives(self) -> None:
        if self._teleop and time.monotonic() - self._teleop_heard > TAKEOVER_LEASE_S:
            log.warning("takeover ended: no teleop message for %.0f s", TAKEOVER_LEASE_S)
            self._on_takeover(False)
        active = self.goals.active
        # With requests still queued this loop is behind, not the owner silent.
        silent_owner = active.owner if active and not self.inbox.pending else None
        for owner, why in self.deadman.lost_owners(silent_owner):
            self._executive_lost(owner, why)

    # -- dispatch -----------------------------------------------------------------------
    def _handle(self, name: str, item: Any) -> None:
        try:
            if name == "cmd_vel":
                self._on_cmd_vel(protocol.decode(item.payload.to_bytes()))
            elif name == "takeover":
                self._on_takeover(bool(protocol.decode(item.payload.to_bytes()).get("active")))
            elif name.startswith("srv:"):
                self._service(name[4:], item)
            elif name.startswith("act:"):
                _, action, part = name.split(":")
                self._action(action, part, item)
        except (protocol.ProtocolError, ValueError, TypeError, KeyError, IndexError) as exc:
            if isinstance(item, zenoh.Query):
                reply_error(item, f"bad request: {exc}")
        except Unsupported as exc:
            if isinstance(item, zenoh.Query):
                reply_error(item, f"unsupported: {exc}")
        except Exception as exc:  # noqa: BLE001 - a driver bug must not take the server down
            log.exception("request %s failed", name)
            if isinstance(item, zenoh.Query):
                reply_error(item, f"backend error: {type(exc).__name__}: {exc}"[:300])

    def _service(self, name: str, query: zenoh.Query) -> None:
        request = request_of(query)
        self.deadman.heard(request.get("owner"))
        if name == "state":
            reply(query, self.snapshot())
        elif name == "step":
            self._step(query, request)
        elif name == "world_info":
            reply(query, self.world_info())
        elif name in ("camera/rgb", "camera/ir"):
            frame = self.driver.camera(name.split("/")[1])
            reply_bytes(query, frame.png, {"v": protocol.SCHEMA_VERSION, **frame.meta()})
        elif name == "perception":
            reply(query, self.perception.handle(request))
        elif name == "view_poses":
            from eva_backend.viewpoints import view_poses_reply

            reply(query, view_poses_reply(self, request))
        elif name == "plan":
            reply(query, self.plan(request).to_wire())
        elif name in self._extra:
            reply(query, self._extra[name](request))

    def _step(self, query: zenoh.Query, request: dict[str, Any]) -> None:
        if self.speed is not None:
            reply_error(query, "backend is free-running; wait on its clock instead of stepping")
            return
        dt = float(request.get("dt", 0.1))
        if not MIN_STEP_REQUEST_S <= dt <= MAX_STEP_REQUEST_S:  # nan fails too
            reply_error(
                query, f"dt must be from {MIN_STEP_REQUEST_S} to {MAX_STEP_REQUEST_S} seconds"
            )
            return
        self._advance(dt)
        reply(query, self.snapshot())
        # The executive ticks now; work the answer did not need runs meanwhile.
        self._settle()

    def _settle(self) -> None:
        try:
            self.driver.settle()
        except Exception:  # noqa: BLE001 - the step is answered: a driver bug is logged
            log.exception("driver settle after srv/step failed")

    def _action(self, action: str, part: str, query: zenoh.Query) -> None:
        request = request_of(query)
        goal_id = str(request.get("goal_id", ""))
        if part == "send_goal":
            goal = request.get("goal", {})
            if not isinstance(goal, dict):
                raise ValueError("'goal' must be an object")
            owner = request.get("owner")
            self.deadman.heard(owner)
            reason = self.send_goal(goal_id, action, goal, str(owner) if owner else None)
            answer = {
                "goal_id": goal_id,
                "accepted": reason is None,
                "reason": None if reason is None else str(reason),
            }
            message = getattr(reason, "message", None)
            if message:
                answer["message"] = message
                log.info("goal %s (%s) rejected: %s", goal_id, action, message)
            reply(query, answer)
        elif part == "cancel":
            canceled = self.goals.cancel(goal_id, self.driver.now())
            if canceled:
                self.driver.stop()
            reply(query, {"goal_id": goal_id, "canceled": canceled})
        elif part == "result":
            record = self.goals.get(goal_id)
            body = record.to_wire() if record else {"status": "unknown"}
            reply(query, {"goal_id": goal_id, **body})

    # -- goals --------------------------------------------------------------------------
    def send_goal(
        self, goal_id: str, action: str, goal: dict[str, Any], owner: str | None = None
    ) -> str | None:
        """Accept (None) or reject (a reason) a goal; an accepted one preempts the old."""
        from eva_backend.velocity_goals import velocity_goal

        if not goal_id or _far_off(goal):
            return Reason.INVALID_GOAL
        if self.goals.known(goal_id):
            return Reason.DUPLICATE_GOAL
        if action not in MOTION_ACTIONS:
            return Reason.UNKNOWN_ACTION
        if self._teleop:
            return Reason.TELEOP
        own = action in self.driver.capabilities
        if not own and not (
            "velocity" in self.driver.capabilities and action in ("rotate", "circle", "recovery")
        ):
            return Reason.UNSUPPORTED  # before the preemption: it preempts nothing
        now = self.driver.now()
        if self.goals.active is not None:
            # The driver drives one goal at a time: the running one stops before the new
            # one is tried, so a goal the driver itself refuses has stopped it too.
            self.goals.end_active(now, ABORTED, Reason.PREEMPTED)
            self.driver.stop()
        runner = self.driver.start_goal(action, goal) if own else velocity_goal(self, action, goal)
        if isinstance(runner, str):
            return runner
        self.goals.begin(GoalRecord(goal_id, action, owner, "accepted", started=now), runner)
        return None

    def _goal_ended(self, record: GoalRecord) -> None:
        publisher = self._publishers.get("result")
        if publisher is not None:
            wire = record.to_wire(plan=False)
            publisher.put(protocol.encode({"goal_id": record.goal_id, **wire}))

    def _executive_lost(self, owner: str, why: str) -> None:
        """The executive that owns goals is gone: apply the driver's dead-man policy."""
        owned = self.goals.owned_by(owner)
        if not owned:
            return
        now = self.driver.now()
        stopped = self.driver.deadman_policy == "stop"
        if stopped:
            for record in owned:
                self.goals.cancel(record.goal_id, now, Reason.EXECUTIVE_LOST)
            self.driver.stop()
        event = {
            "t": now,
            "event": "executive_lost",
            "owner": owner,
            "why": why,
            "policy": self.driver.deadman_policy,
            "goals": [r.goal_id for r in owned],
            "stopped": stopped,
        }
        self.events.append(event)
        log.warning(
            "executive %s lost (%s): %s",
            owner,
            why,
            "goals canceled, robot stopped" if stopped else "letting the goal finish",
        )

    def plan(self, request: dict[str, Any]) -> PlanLength:
        """``srv/plan`` ``{goal: [x, y]}``: the driver's planned path length from the
        estimated pose; ``reason: unsupported`` when the driver has no ``plan``."""
        goal = request.get("goal")
        if (
            not isinstance(goal, (list, tuple))
            or len(goal) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in goal)
            or not all(math.isfinite(v) for v in goal)
        ):
            raise ValueError("'goal' must be [x, y], two finite numbers")
        if "plan" not in self.driver.capabilities:
            return PlanLength(
                False,
                None,
                Reason.UNSUPPORTED,
                "this robot's planner cannot be asked for a path length",
            )
        try:
            return self.driver.plan_length((float(goal[0]), float(goal[1])))
        except Unsupported as exc:
            return PlanLength(False, None, Reason.UNSUPPORTED, str(exc))

    # -- teleop -------------------------------------------------------------------------
    def _on_takeover(self, active: bool) -> None:
        self._teleop_heard = time.monotonic()
        if active == self._teleop:
            # No change: a teleop tool says where it stands when it links (release, no
            # takeover). Stopping here would cancel the goal an autonomous mission drives.
            return
        if active:
            self.goals.end_active(self.driver.now(), CANCELED, Reason.TELEOP)
        self._teleop = active
        self.driver.set_teleop(active)
        if "velocity" in self.driver.capabilities:
            self.driver.stop()
        self._teleop_moving = False
        # A command that arrived just before the takeover (another subscriber's thread)
        # still counts while it is fresh.
        if active and self.driver.now() - self._teleop_cmd_t <= TELEOP_DEADMAN_S:
            self._drive(*self._teleop_cmd)

    def _on_cmd_vel(self, message: dict[str, Any]) -> None:
        linear = float(message.get("linear", 0.0))
        angular = float(message.get("angular", 0.0))
        if not (math.isfinite(linear) and math.isfinite(angular)):
            raise ValueError("cmd_vel must be finite")
        self._teleop_cmd = (linear, angular)
        self._teleop_cmd_t = self.driver.now()
        self._teleop_heard = time.monotonic()
        if self._teleop:
            self._drive(linear, angular)

    def _drive(self, linear: float, angular: float) -> None:
        if "velocity" not in self.driver.capabilities:
            return
        self._teleop_moving = True
        self.driver.set_velocity(linear, angular)

    def _teleop_deadman(self, now: float) -> None:
        if self._teleop_moving and now - self._teleop_cmd_t > TELEOP_DEADMAN_S:
            self.driver.stop()
            self._teleop_moving = False

    # -- views --------------------------------------------------------------------------
    def snapshot(self) -> Snapshot:
        d = self.driver
        now = d.now()
        battery = self._guarded("battery()", d.battery)
        gas = self._guarded("gas()", d.gas)
        return {
            "t": now,
            "pose": d.pose().to_wire(),
            "velocity": d.velocity().to_wire(),
            "battery": round(battery.level, 4) if battery else None,
            "charging": bool(battery.charging) if battery else False,
            "gas": round(gas.level, 3) if gas else None,
            "gas_t": gas.t if gas else None,
            "teleop": self._teleop,
            "localisation": d.localisation().to_wire(),
            "goals": {r.goal_id: r.to_wire(plan=False) for r in self.goals.recent(now)},
        }

    def world_info(self) -> WorldInfo:
        info = self.driver.info()
        return {
            "world": info.world,
            "map": self.map_wire(),
            "start": list(info.start) if info.start else None,
            "dock": list(info.dock) if info.dock else None,
            "gas_detectors": [
                {"id": g.id, "position": list(g.position)} for g in info.gas_detectors
            ],
            "capabilities": sorted(self.capabilities),
            "lockstep": self.speed is None,
            "t": self.driver.now(),
        }

    @property
    def capabilities(self) -> set[str]:
        caps = set(self.driver.capabilities)
        if "velocity" in caps:
            caps |= {"rotate", "circle", "recovery", "teleop"}
        if self.speed is not None:
            caps.discard("lockstep")
        return caps

    def map_wire(self) -> MapWire:
        if self._map_wire is None:
            self._map_wire = encode_map(self.driver.grid_map()).to_wire()
        return self._map_wire

    @property
    def perception(self) -> Any:
        if self._perception is None:
            from eva_backend.perception import PerceptionService

            self._perception = PerceptionService(self.driver.grid_map)
        return self._perception

    def costmap(self) -> Any:
        """The driver's costmap, else one the server keeps from the map and the scans."""
        own = self.driver.costmap()
        if own is not None:
            return own
        if self._own_costmap is None:
            from sim_backend.costmap import Costmap

            self._own_costmap = Costmap(self.driver.grid_map())
        return self._own_costmap

    # -- publications -------------------------------------------------------------------
    def _take_scans(self) -> None:
        scans = self.driver.take_scans()
        if not scans:
            return
        # (_own_costmap first: asking the driver for its costmap would settle it early)
        own_costmap = self._own_costmap is not None and self.driver.costmap() is None
        for scan in scans:
            if self._perception is not None:
                self._perception.on_scan(scan)
            if own_costmap:
                self._update_own_costmap(scan)
            self._put("scan", scan.to_wire)

    def _update_own_costmap(self, scan: Scan) -> None:
        self._own_costmap.update_from_scan(
            scan.pose, scan.ranges, scan.angle_min, scan.angle_increment, scan.range_max
        )

    def _publish_periodic(self, now: float) -> None:
        d = self.driver
        if self._due("pose", now, POSE_PERIOD_S):
            self._put("pose", lambda: d.pose().to_wire())
            odom = getattr(d, "odometry", None)
            if odom is not None:
                self._put("odom", odom)
        gas = self._guarded("gas()", d.gas)
        if gas is not None and self._last_pub.get("gas_t") != gas.t:
            self._last_pub["gas_t"] = gas.t
            self._put("gas", gas.to_wire)
        if self._due("battery", now, BATTERY_PERIOD_S):
            battery = self._guarded("battery()", d.battery)
            if battery is not None:
                self._put("battery", battery.to_wire)
        for reading in self._guarded("take_site_readings()", d.take_site_readings) or []:
            key = f"site:{reading.id}"
            if key not in self._publishers:
                self._publishers[key] = self.session.declare_publisher(
                    protocol.site_gas_key(reading.id)
                )
            self._put(key, reading.to_wire)

    def _due(self, name: str, now: float, period: float) -> bool:
        last = self._last_pub.get(name)
        if last is not None and now - last < period - 1e-6:
            return False
        self._last_pub[name] = now
        return True

    def _put(self, name: str, build: Callable[[], Mapping[str, Any]]) -> None:
        publisher = self._publishers.get(name)
        if publisher is None:
            return
        # zenoh's stub says matching_status is a bool; it is a MatchingStatus (zenoh 1.x).
        status = publisher.matching_status
        if not status.matching:  # type: ignore[attr-defined]
            return  # nobody listens: skip the encoding
        message = self._guarded(f"the {name} message", build)
        if message is not None:
            publisher.put(protocol.encode(message))

    def _publish_clock(self) -> None:
        # A lockstep executive steps instead of listening: often nobody does.
        self._put("clock", lambda: {"t": self.driver.now()})


# No map is this large: a goal point beyond it is off every map, and the grid arithmetic
# of a driver would overflow on it (1e308 m became an OverflowError, not invalid_goal).
MAX_GOAL_COORD_M = 1e5


def _far_off(goal: Mapping[str, Any]) -> bool:
    """Whether a goal's point (``pose``, ``center``) lies beyond any map."""
    for key in ("pose", "center"):
        point = goal.get(key)
        if isinstance(point, list) and any(
            isinstance(v, (int, float)) and abs(v) > MAX_GOAL_COORD_M for v in point[:2]
        ):
            return True
    return False


def _warm_up() -> None:
    """Import what the first perception, view-pose and plan requests need (about a
    second of CPU) while the robot is idle, so that the first such request does not
    hold the loop for that long. Import errors surface when the request comes."""
    import contextlib

    with contextlib.suppress(Exception):
        import scipy.sparse.csgraph  # noqa: F401

        import eva_missions.perception.obstacles  # noqa: F401
        import eva_missions.perception.outline  # noqa: F401


def encode_map(grid_map: Any) -> MapMessage:
    """The driver's map in its wire form (``GridMap.to_png``)."""
    return MapMessage(
        resolution=float(grid_map.resolution),
        origin=(float(grid_map.origin[0]), float(grid_map.origin[1]), 0.0),
        width=int(grid_map.width),
        height=int(grid_map.height),
        png=grid_map.to_png(),
    )
