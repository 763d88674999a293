"""What the console knows of every robot, fed by Zenoh, and the commands it sends.

One zenoh client session (on a running executive's control endpoint, or a backend's
own endpoint) carries everything. Subscriptions use a robot wildcard (``eva/*/pose``,
...) so that every robot behind the endpoint is seen; the backends' liveliness tokens
say which robots are alive (the page's selector). Zenoh callbacks only hand the payload
to the asyncio loop (``call_soon_threadsafe``); the loop folds it into a ``RobotView``
and fans it out to the pages watching that robot. Blocking zenoh queries (world info,
camera frames, mission commands, obstacle snapshots) run in worker threads.

Nothing here polls while no page is open: the periodic work (operator heartbeat,
obstacle snapshots, the gas map, goal tracking, the planned path) runs only for robots
someone watches.
"""

from __future__ import annotations

import asyncio
import base64
import itertools
import math
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
import zenoh

from eva_missions import protocol
from eva_missions.protocol import Keys
from eva_missions.transport.errors import BackendMissing, RemoteError, TransportError
from eva_missions.transport.rpc import RpcClient

PATH_STEP_M = 0.05  # a path point each time the robot moved this far
MAX_PATH_POINTS = 20000
MAX_GAS_SAMPLES = 20000
MAX_ALARMS = 50
TICK_S = 0.5  # period of the loop's housekeeping
HEARTBEAT_S = 1.0
# An obstacle snapshot runs the backend's detector in its loop (tens of ms, more on a
# busy machine): ask every 5 s, and every 20 s while the answer does not change.
OBSTACLES_S = 5.0
OBSTACLES_STEADY_S = 20.0
GAS_MAP_S = 3.0
PLAN_S = 0.5  # the backend's state is read this often for the running goal's plan_rev
GAS_MAP_MIN_READINGS = 10
GAS_MAP_MARGIN_M = 0.5
CAMERA_REUSE_S = 0.1  # a frame fetched this recently is served again to a second page
# A camera call that fails (the backend busy past the call's timeout, its link lapsing
# for a moment) serves the last frame instead, marked stale, if it is this recent; an
# older one is no picture of now, and the request fails.
CAMERA_STALE_S = 15.0
# A frame is rendered and encoded in milliseconds, but an operator's link to the robot
# may be slow and the robot's computer busy: the first frame of a page has no older one
# to stand in, and the hub's call timeout (3 s) failed it in a loaded test run.
CAMERA_CALL_S = 5.0
JPEG_QUALITY = 80
TELEOP_SILENCE_S = 1.0  # a driving page sends every 0.1 s; this much silence releases it
CLIENT_QUEUE = 400  # messages buffered for a slow page before it is dropped
GOAL_STALE_S = 600.0
UNKNOWN_GREY = 205  # map_server's grey for unknown cells
VIEW_MARGIN_M = 0.5

ROBOT_STREAMS = {
    "pose": "eva/*/pose",
    "battery": "eva/*/battery",
    "gas": "eva/*/gas",
    "tree": "eva/*/mission/tree",
    "status": "eva/*/mission/status",
    "question": "eva/*/mission/question",
    "alarm": "eva/*/mission/alarm",
    "action_status": "eva/*/action/status",
    # each journal event as it is written (docs/console.md): checkpoints, photos and the
    # executive's word on goto goals are drawn from these
    "event": "eva/*/mission/event",
}
SITE_DETECTORS = protocol.SITE_GAS_ALL
BACKEND_ALIVE = "eva/*/backend/alive"
EXECUTIVE_ALIVE = "eva/*/mission/alive"


class ConsoleError(RuntimeError):
    """A command the console could not carry out; the message is one line for the page,
    ``status`` the HTTP status that says why (409: the mission refused it, 503: no
    mission answers, 502: the link failed)."""

    def __init__(self, message: str, status: int = 502) -> None:
        super().__init__(message)
        self.status = status


@dataclass
class ClickGoal:
    """A goal sent from the map: ``queued`` -> ``driving`` -> ``reached`` | ``failed``, or
    ``replaced`` (a later click replaced it) | ``cancelled`` (Esc) on the way."""

    gid: int
    goal: list[float]
    state: str = "queued"
    reason: str | None = None
    goal_id: str | None = None  # the backend's navigate goal that drives it
    sent: float = field(default_factory=time.monotonic)

    def record(self) -> dict[str, Any]:
        return {"id": self.gid, "goal": self.goal, "state": self.state, "reason": self.reason}


@dataclass
class RobotView:
    """Everything heard about one robot (and its mission), ready for a new page."""

    robot: str
    backend_alive: bool = False
    executive_alive: bool = False
    world: dict[str, Any] | None = None
    map_png: bytes | None = None
    pose: dict[str, Any] | None = None
    path: list[list[float]] = field(default_factory=list)
    battery: dict[str, Any] | None = None
    gas_samples: list[list[float]] = field(default_factory=list)
    gas_map: dict[str, Any] | None = None
    gas_dirty: bool = False
    tree: dict[str, Any] | None = None
    status: dict[str, Any] | None = None
    questions: OrderedDict[str, dict[str, Any]] = field(default_factory=OrderedDict)
    alarms: OrderedDict[str, dict[str, Any]] = field(default_factory=OrderedDict)
    obstacles: list[dict[str, Any]] = field(default_factory=list)
    obstacles_steady: int = 0  # snapshots in a row that changed nothing
    goals: list[ClickGoal] = field(default_factory=list)
    checkpoints: dict[str, dict[str, Any]] = field(default_factory=dict)
    photos: list[dict[str, Any]] = field(default_factory=list)
    plan: dict[str, Any] | None = None  # {goal_id, rev, points} of the running navigate goal
    teleop_owner: int | None = None
    teleop_heard: float = 0.0  # wall clock of the owner's last message
    heard: bool = False  # a liveliness token came: a robot, not a name a page asked for
    backend_teleop: bool = False  # the backend's own word (its state, every PLAN_S)...
    backend_teleop_at: float = 0.0  # ...read at this wall clock (stale while unwatched)
    world_pending: bool = False
    seen_goal_ids: set[str] = field(default_factory=set)

    def snapshot(self) -> dict[str, Any]:
        """The page's starting state (the map picture is fetched separately)."""
        return {
            "type": "snapshot",
            "robot": self.robot,
            "backend_alive": self.backend_alive,
            "executive_alive": self.executive_alive,
            "world": self.world,
            "pose": self.pose,
            "path": list(self.path),  # a copy: it grows before the page is sent it
            "battery": self.battery,
            "gas": self.gas_samples[-2000:],
            "gas_map": self.gas_map,
            "tree": self.tree,
            "status": self.status,
            "questions": list(self.questions.values()),
            "alarms": list(self.alarms.values()),
            "obstacles": self.obstacles,
            "goals": [g.record() for g in self.goals],
            "checkpoints": list(self.checkpoints.values()),
            "photos": self.photos,
            "plan": self.plan,
            "teleop_driving": self.teleop_owner is not None,
        }

    def new_run(self) -> None:
        """The backend came back: what it had shown (path, gas, obstacles, goals) is over."""
        self.path, self.gas_samples, self.gas_map, self.obstacles = [], [], None, []
        self.obstacles_steady = 0
        self.goals, self.gas_dirty = [], False
        self.checkpoints, self.photos, self.plan = {}, [], None
        self.seen_goal_ids.clear()

    def add_pose(self, pose: dict[str, Any]) -> bool:
        """Keep the pose; True when it extends the path."""
        self.pose = pose
        x, y = float(pose.get("x", 0.0)), float(pose.get("y", 0.0))
        if self.path and math.hypot(x - self.path[-1][0], y - self.path[-1][1]) < PATH_STEP_M:
            return False
        self.path.append([round(x, 3), round(y, 3)])
        del self.path[:-MAX_PATH_POINTS]
        return True


class Client:
    """One open page: the robot it watches and its outgoing message queue."""

    _ids = itertools.count(1)

    def __init__(self, robot: str) -> None:
        self.cid = next(self._ids)
        self.robot = robot
        self.queue: asyncio.Queue[dict[str, Any] | None] = asyncio.Queue(CLIENT_QUEUE)
        self.overflowed = False

    def send(self, message: dict[str, Any]) -> None:
        try:
            self.queue.put_nowait(message)
        except asyncio.QueueFull:
            self.overflowed = True  # the page cannot keep up: the server closes it


class Hub:
    """The console's model of the robots behind one zenoh session."""

    def __init__(
        self, session: zenoh.Session, loop: asyncio.AbstractEventLoop, call_timeout_s: float = 3.0
    ) -> None:
        self.session = session
        self.loop = loop
        self.rpc = RpcClient(session, call_timeout_s)
        self.robots: dict[str, RobotView] = {}
        self.detectors: dict[str, dict[str, Any]] = {}
        self.clients: dict[int, Client] = {}
        self._entities: list[Any] = []
        self._publishers: dict[tuple[str, str], Any] = {}
        self._camera: dict[tuple[str, str], tuple[float, bytes, dict[str, Any]]] = {}
        self._camera_locks: dict[tuple[str, str], asyncio.Lock] = {}
        self._goal_ids = itertools.count(1)
        self._last: dict[str, float] = {}
        self._busy: set[str] = set()

    # -- zenoh side (callbacks only hand over) -----------------------------------------------
    def start(self) -> None:
        for name, key in ROBOT_STREAMS.items():
            self._entities.append(self.session.declare_subscriber(key, self._forward(name)))
        self._entities.append(
            self.session.declare_subscriber(SITE_DETECTORS, self._forward("site"))
        )
        liveliness = self.session.liveliness()
        for name, key in (("backend", BACKEND_ALIVE), ("executive", EXECUTIVE_ALIVE)):
            self._entities.append(
                liveliness.declare_subscriber(key, self._forward_token(name), history=True)
            )

    def _forward(self, name: str) -> Callable[[zenoh.Sample], None]:
        def callback(sample: zenoh.Sample) -> None:
            self._hand_over(self._on_sample, name, str(sample.key_expr), sample.payload.to_bytes())

        return callback

    def _forward_token(self, name: str) -> Callable[[zenoh.Sample], None]:
        def callback(sample: zenoh.Sample) -> None:
            alive = sample.kind == zenoh.SampleKind.PUT
            self._hand_over(self._on_token, name, str(sample.key_expr), alive)

        return callback

    def _hand_over(self, handler: Callable[..., None], *args: Any) -> None:
        try:
            self.loop.call_soon_threadsafe(handler, *args)
        except RuntimeError:
            pass  # the loop has closed: the console is shutting down

    def close(self) -> None:
        for entity in self._entities:
            entity.undeclare()
        self._entities.clear()
        for publisher in self._publishers.values():
            publisher.undeclare()
        self._publishers.clear()

    # -- folding messages in (on the loop) --------------------------------------------------
    def view(self, robot: str) -> RobotView:
        view = self.robots.get(robot)
        if view is None:
            view = self.robots[robot] = RobotView(robot)
        return view

    def peek(self, robot: str) -> RobotView:
        """The view of ``robot`` if heard of, else an empty one that is not kept (a request
        naming a robot must not add it to the selector)."""
        return self.robots.get(robot) or RobotView(robot)

    def _on_token(self, name: str, key: str, alive: bool) -> None:
        robot = key.split("/")[1]
        view = self.view(robot)
        view.heard = True
        if name == "backend":
            if alive and not view.backend_alive:  # (re)appeared: a new run, maybe a new world
                if view.world is not None:
                    view.new_run()
                    self.broadcast(robot, view.snapshot())
                self.loop.create_task(self.load_world(robot))
            view.backend_alive = alive
        else:
            if alive and not view.executive_alive:
                view.tree, view.status = None, None  # a (new) mission: forget the old one
                view.questions.clear()
            view.executive_alive = alive
        self.broadcast(
            robot,
            {
                "type": "links",
                "backend_alive": view.backend_alive,
                "executive_alive": view.executive_alive,
            },
        )
        self.broadcast_all({"type": "robots", "robots": self.robot_list()})

    def _on_sample(self, name: str, key: str, payload: bytes) -> None:
        try:
            message = protocol.decode(payload)
        except protocol.ProtocolError:
            return  # not ours to show; the sender's own tools report it
        if name == "site":
            self._on_detector(message)
            return
        robot = key.split("/")[1]
        view = self.view(robot)
        handler = getattr(self, f"_on_{name}")
        handler(view, message)

    def _on_pose(self, view: RobotView, message: dict[str, Any]) -> None:
        pose = {k: message.get(k) for k in ("t", "x", "y", "yaw")}
        extended = view.add_pose(pose)
        self.broadcast(view.robot, {"type": "pose", "pose": pose, "path_point": extended})

    def _on_battery(self, view: RobotView, message: dict[str, Any]) -> None:
        view.battery = {k: message.get(k) for k in ("t", "level", "charging")}
        self.broadcast(view.robot, {"type": "battery", "battery": view.battery})

    def _on_gas(self, view: RobotView, message: dict[str, Any]) -> None:
        try:
            sample = [round(float(message[k]), 3) for k in ("x", "y", "level")]
        except (KeyError, TypeError, ValueError):
            return
        view.gas_samples.append(sample)
        del view.gas_samples[:-MAX_GAS_SAMPLES]
        view.gas_dirty = True
        self.broadcast(view.robot, {"type": "gas", "sample": sample})

    def _on_tree(self, view: RobotView, message: dict[str, Any]) -> None:
        view.tree = message.get("tree")
        self.broadcast(view.robot, {"type": "tree", "tree": view.tree})

    def _on_status(self, view: RobotView, message: dict[str, Any]) -> None:
        view.status = {k: v for k, v in message.items() if k != "v"}
        self.broadcast(view.robot, {"type": "status", "status": view.status})
        self._questions_of_status(view, message.get("questions"))

    def _questions_of_status(self, view: RobotView, open_questions: Any) -> None:
        """The status lists the open questions: one asked before the console heard the
        mission is shown from it, and one no longer listed was closed unheard."""
        if not isinstance(open_questions, list):
            return
        listed = {str(q.get("qid")): q for q in open_questions if isinstance(q, dict)}
        for qid, question in listed.items():
            if qid not in view.questions:
                self._on_question(view, {**question, "answer": None})
        for qid, record in view.questions.items():
            if record.get("answer") is None and qid not in listed:
                record.update(answer="", how="closed")
                self.broadcast(view.robot, {"type": "question", "question": record})

    def _on_question(self, view: RobotView, message: dict[str, Any]) -> None:
        record = {k: v for k, v in message.items() if k != "v"}
        view.questions[str(record.get("qid"))] = record
        while len(view.questions) > MAX_ALARMS:
            view.questions.popitem(last=False)
        self.broadcast(view.robot, {"type": "question", "question": record})

    def _on_alarm(self, view: RobotView, message: dict[str, Any]) -> None:
        record = {k: v for k, v in message.items() if k != "v"}
        key = f"{record.get('detector')}@{record.get('raised_at')}"
        view.alarms.pop(key, None)
        view.alarms[key] = record
        while len(view.alarms) > MAX_ALARMS:
            view.alarms.popitem(last=False)
        self.broadcast(view.robot, {"type": "alarm", "alarm": record})

    def _on_action_status(self, view: RobotView, message: dict[str, Any]) -> None:
        goal_id = message.get("goal_id")
        for goal in view.goals:
            if goal.goal_id is not None and goal.goal_id == goal_id:
                self._settle(view, goal, message)

    def _on_event(self, view: RobotView, message: dict[str, Any]) -> None:
        """Journal events that the map shows: checkpoints, photos, goto outcomes."""
        kind, node = message.get("type"), str(message.get("node"))
        raw = message.get("detail")
        detail: dict[str, Any] = raw if isinstance(raw, dict) else {}
        if kind in ("checkpoint_start", "checkpoint_reached", "checkpoint_skipped"):
            key = f"{node}#{detail.get('index')}"
            point = view.checkpoints.setdefault(key, {"node": node, "index": detail.get("index")})
            if kind == "checkpoint_start":
                point.update(point=detail.get("point"), state="current")
            else:
                point["state"] = "visited" if kind == "checkpoint_reached" else "skipped"
                point["reason"] = detail.get("reason")
            self.broadcast(view.robot, {"type": "checkpoint", "checkpoint": dict(point)})
        elif kind == "photo":
            photo = {
                "node": node,
                "photo": detail.get("photo"),
                "pose": detail.get("pose"),
                "target": detail.get("target"),
                "t": message.get("t"),
            }
            view.photos.append(photo)
            del view.photos[:-MAX_ALARMS]
            self.broadcast(view.robot, {"type": "photo", "photo": photo})
        elif kind in GOTO_OUTCOMES:
            self._goto_outcome(view, detail, kind)

    def _goto_outcome(self, view: RobotView, detail: dict[str, Any], kind: str) -> None:
        """The executive's own word on a click goal (matched by position, oldest first).

        A replaced or cancelled goal may have been marked ``failed`` (its navigate goal
        ended ``canceled``) before the event that says why arrives: that is corrected."""
        goal = detail.get("goal")
        if not isinstance(goal, list) or len(goal) < 2:
            return
        state, settles = GOTO_OUTCOMES[kind]
        if kind == "goto_dropped" and detail.get("reason") == "cancelled":
            state = "cancelled"
        for click in view.goals:
            open_ = click.state in settles or (
                state in ("replaced", "cancelled")
                and (click.state, click.reason) == ("failed", protocol.CANCELED)
            )
            if open_ and math.dist(click.goal, goal[:2]) < 1e-3:
                click.state = state
                click.reason = str(detail.get("reason", "skipped")) if state == "failed" else None
                self.broadcast(view.robot, {"type": "goal", "goal": click.record()})
                return

    def _on_detector(self, message: dict[str, Any]) -> None:
        detector = {k: message.get(k) for k in ("id", "position", "level", "t")}
        self.detectors[str(detector["id"])] = detector
        self.broadcast_all({"type": "detector", "detector": detector})

    # -- pages -------------------------------------------------------------------------------
    def robot_list(self) -> list[dict[str, Any]]:
        return [
            {
                "robot": v.robot,
                "backend_alive": v.backend_alive,
                "executive_alive": v.executive_alive,
            }
            for v in sorted(self.robots.values(), key=lambda v: v.robot)
            if v.heard  # (/ws?robot=NAME makes a view for NAME: a name is not a robot)
        ]

    def default_robot(self) -> str:
        alive = [v.robot for v in self.robots.values() if v.backend_alive]
        if protocol.DEFAULT_ROBOT in alive or not alive:
            return protocol.DEFAULT_ROBOT
        return sorted(alive)[0]

    def attach(self, robot: str) -> Client:
        client = Client(robot)
        self.clients[client.cid] = client
        self.welcome(client)
        return client

    def welcome(self, client: Client) -> None:
        view = self.view(client.robot)
        client.send({"type": "robots", "robots": self.robot_list()})
        client.send(view.snapshot())
        client.send({"type": "detectors", "detectors": list(self.detectors.values())})
        if view.backend_alive and view.world is None:
            self.loop.create_task(self.load_world(client.robot))

    def detach(self, client: Client) -> None:
        self.clients.pop(client.cid, None)
        view = self.robots.get(client.robot)
        if view is not None and view.teleop_owner == client.cid:
            self.release_teleop(view)  # the page went away: stop now, not at the dead-man
        if view is not None and not view.heard and client.robot not in self.watched():
            del self.robots[client.robot]  # a name no robot answered to: keep nothing

    def broadcast(self, robot: str, message: dict[str, Any]) -> None:
        for client in self.clients.values():
            if client.robot == robot:
                client.send(message)

    def broadcast_all(self, message: dict[str, Any]) -> None:
        for client in self.clients.values():
            client.send(message)

    def watched(self) -> set[str]:
        return {client.robot for client in self.clients.values()}

    # -- world and map -----------------------------------------------------------------------
    async def load_world(self, robot: str) -> None:
        view = self.view(robot)
        if view.world_pending:
            return
        view.world_pending = True
        try:
            info = await asyncio.to_thread(self.rpc.call, Keys(robot).service("world_info"))
            world, png = await asyncio.to_thread(world_and_map, info)
        except (TransportError, ValueError, OSError) as exc:
            self.broadcast(robot, {"type": "notice", "text": f"world_info: {exc}"})
            return
        finally:
            view.world_pending = False
        view.world, view.map_png = world, png
        self.broadcast(robot, {"type": "world", "world": world})

    # -- commands ------------------------------------------------------------------------------
    async def command(self, robot: str, name: str, request: dict[str, Any]) -> dict[str, Any]:
        """A mission command (pause, resume, cancel, status, answer, goto, capture)."""
        key = Keys(robot).mission(name)
        try:
            answer = await asyncio.to_thread(self.rpc.call, key, request)
        except RemoteError as exc:  # the mission answered: it refuses
            raise ConsoleError(str(exc), 409) from None
        except BackendMissing:
            raise ConsoleError(
                f"no mission answers for robot '{robot}' (eva run or eva watch)", 503
            ) from None
        except TransportError as exc:
            raise ConsoleError(str(exc)) from None
        self.heard_operator(robot)
        return {k: v for k, v in answer.items() if k != "v"}

    async def goto(self, robot: str, x: float, y: float, replace: bool = False) -> dict[str, Any]:
        """Send a click goal; ``replace`` withdraws the goals sent before (executive side:
        the one being driven is cancelled, the queued ones dropped)."""
        answer = await self.command(robot, "goto", {"goal": [x, y], "replace": replace})
        view = self.view(robot)
        goal = ClickGoal(next(self._goal_ids), [round(x, 3), round(y, 3)])
        view.goals = [g for g in view.goals if time.monotonic() - g.sent < GOAL_STALE_S][-19:]
        view.goals.append(goal)
        self.broadcast(robot, {"type": "goal", "goal": goal.record()})
        return {**answer, "goal": goal.record()}

    def heard_operator(self, robot: str) -> None:
        self._last[f"beat:{robot}"] = 0.0  # a command is contact: the next beat may wait

    def teleop(self, client: Client, message: dict[str, Any]) -> None:
        """``{type: takeover, active}`` or ``{type: cmd, linear, angular}`` from a page."""
        from eva_missions.teleop_cli import Limits

        view = self.view(client.robot)
        keys = Keys(client.robot)
        if message.get("type") == "takeover":
            active = bool(message.get("active"))
            if active and view.teleop_owner not in (None, client.cid):
                client.send({"type": "notice", "text": "another page drives this robot"})
                client.send({"type": "teleop", "driving": True, "mine": False})
                return
            fresh = time.monotonic() - view.backend_teleop_at <= 2 * PLAN_S
            if active and view.teleop_owner is None and view.backend_teleop and fresh:
                # taken over by a tool outside this console (eva teleop, another console):
                # two drivers' commands would interleave, and one's release end the other's
                text = "another tool (eva teleop or another console) drives this robot"
                client.send({"type": "notice", "text": text})
                client.send({"type": "teleop", "driving": True, "mine": False})
                return
            if active:
                view.teleop_owner = client.cid
                view.teleop_heard = time.monotonic()
                self._publish(keys.teleop_takeover, {"active": True})
                self._publish(keys.cmd_vel, {"linear": 0.0, "angular": 0.0})
                self._tell_teleop(view)
            elif view.teleop_owner == client.cid:
                self.release_teleop(view)
            return
        if view.teleop_owner != client.cid:
            return  # only the page that took over drives
        view.teleop_heard = time.monotonic()
        limits = Limits()
        linear = _clamp(message.get("linear"), limits.max_linear)
        angular = _clamp(message.get("angular"), limits.max_angular)
        self._publish(keys.cmd_vel, {"linear": linear, "angular": angular})

    def release_teleop(self, view: RobotView) -> None:
        keys = Keys(view.robot)
        self._publish(keys.cmd_vel, {"linear": 0.0, "angular": 0.0})
        self._publish(keys.teleop_takeover, {"active": False})
        view.teleop_owner = None
        view.backend_teleop = False  # (until the next state says otherwise)
        self._tell_teleop(view)

    def _tell_teleop(self, view: RobotView) -> None:
        """Each page of the robot learns whether a page drives it, and whether it is itself."""
        for client in self.clients.values():
            if client.robot == view.robot:
                mine = client.cid == view.teleop_owner
                driving = view.teleop_owner is not None
                client.send({"type": "teleop", "driving": driving, "mine": mine})

    def _publish(self, key: str, message: dict[str, Any]) -> None:
        publisher = self._publishers.get(("pub", key))
        if publisher is None:
            publisher = self._publishers[("pub", key)] = self.session.declare_publisher(key)
        publisher.put(protocol.encode(message))

    async def camera(self, robot: str, kind: str) -> tuple[bytes, dict[str, Any]]:
        """A JPEG of the robot's ``rgb`` or ``ir`` camera and the frame's metadata; for a
        failed call, the last frame of the last CAMERA_STALE_S with ``stale`` (why) in
        its metadata."""
        slot = (robot, kind)
        lock = self._camera_locks.setdefault(slot, asyncio.Lock())
        async with lock:  # pages asking at once share one backend query
            cached = self._camera.get(slot)
            if cached is not None and time.monotonic() - cached[0] < CAMERA_REUSE_S:
                return cached[1], cached[2]
            key = Keys(robot).service(f"camera/{kind}")
            try:
                png, meta = await asyncio.to_thread(
                    self.rpc.call_raw, key, protocol.encode({}), CAMERA_CALL_S
                )
                jpeg = await asyncio.to_thread(png_to_jpeg, png)
            except TransportError as exc:
                if cached is not None and time.monotonic() - cached[0] < CAMERA_STALE_S:
                    return cached[1], {**cached[2], "stale": str(exc)}
                raise ConsoleError(str(exc)) from None
            except ValueError as exc:
                raise ConsoleError(f"{key}: {exc}") from None
            self._camera[slot] = (time.monotonic(), jpeg, meta)
            return jpeg, meta

    # -- housekeeping for watched robots ----------------------------------------------------
    async def run_housekeeping(self) -> None:
        while True:
            await asyncio.sleep(TICK_S)
            for robot in self.watched():
                self._housekeep(robot)

    def _housekeep(self, robot: str) -> None:
        view = self.view(robot)
        now = time.monotonic()
        if view.teleop_owner is not None and now - view.teleop_heard > TELEOP_SILENCE_S:
            # the driving page went quiet (frozen, throttled, cut off): it is not in control
            self.broadcast(
                robot, {"type": "notice", "text": "teleop released: the page fell silent"}
            )
            self.release_teleop(view)
        if view.executive_alive and self._due(f"beat:{robot}", HEARTBEAT_S, now):
            # an operator station is open: the mission's comms guard counts on this
            self._publish(Keys(robot).mission("heartbeat"), {"tool": "console"})
        period = OBSTACLES_STEADY_S if view.obstacles_steady >= 2 else OBSTACLES_S
        if view.backend_alive and self._due(f"obst:{robot}", period, now):
            self._spawn(f"obst:{robot}", self._refresh_obstacles(view))
        if view.gas_dirty and self._due(f"gas:{robot}", GAS_MAP_S, now):
            self._spawn(f"gas:{robot}", self._refresh_gas_map(view))
        if view.backend_alive and self._due(f"plan:{robot}", PLAN_S, now):
            self._spawn(f"state:{robot}", self._read_state(view))

    async def _read_state(self, view: RobotView) -> None:
        """The backend's state: the click goals' navigate goals, and the plan of the
        running navigate goal (fetched again only when its ``plan_rev`` changes)."""
        try:
            state = await asyncio.to_thread(self.rpc.call, Keys(view.robot).service("state"))
        except TransportError:
            return
        view.backend_teleop, view.backend_teleop_at = bool(state.get("teleop")), time.monotonic()
        goals = state.get("goals") or {}
        if any(g.state in ("queued", "driving") for g in view.goals):
            self._track_goals(view, goals)
        view.seen_goal_ids.update(goals)  # goals before a click are never the click's
        await self._refresh_plan(view, goals)

    async def _refresh_plan(self, view: RobotView, goals: dict[str, Any]) -> None:
        running = next(
            (
                (goal_id, record)
                for goal_id, record in goals.items()
                if record.get("action") == "navigate"
                and record.get("status") in (protocol.ACCEPTED, protocol.EXECUTING)
            ),
            None,
        )
        rev = (running[1].get("feedback") or {}).get("plan_rev") if running else None
        if running is None or rev is None:  # no goal, or a driver without a plan
            if view.plan is not None:
                view.plan = None
                self.broadcast(view.robot, {"type": "plan", "plan": None})
            return
        goal_id = running[0]
        if view.plan is not None and (view.plan["goal_id"], view.plan["rev"]) == (goal_id, rev):
            return
        key = Keys(view.robot).action("navigate", "result")
        try:
            record = await asyncio.to_thread(self.rpc.call, key, {"goal_id": goal_id})
        except TransportError:
            return
        points = (record.get("feedback") or {}).get("plan")
        if isinstance(points, list):
            view.plan = {"goal_id": goal_id, "rev": rev, "points": points}
            self.broadcast(view.robot, {"type": "plan", "plan": view.plan})

    def _due(self, name: str, period: float, now: float) -> bool:
        if now - self._last.get(name, -math.inf) < period:
            return False
        self._last[name] = now
        return True

    def _spawn(self, name: str, job: Any) -> None:
        """Run ``job`` unless the previous one of the same name is still going."""
        if name in self._busy:
            job.close()
            return
        self._busy.add(name)

        async def wrapped() -> None:
            try:
                await job
            finally:
                self._busy.discard(name)

        self.loop.create_task(wrapped())

    async def _refresh_obstacles(self, view: RobotView) -> None:
        key = Keys(view.robot).service("perception")
        try:
            answer = await asyncio.to_thread(self.rpc.call, key, {"op": "snapshot"})
        except TransportError:
            return  # a backend without perception, or busy: the map keeps the last list
        obstacles = answer.get("obstacles") if answer.get("ok") else None
        if not isinstance(obstacles, list):
            return
        if obstacles == view.obstacles:
            view.obstacles_steady += 1
            return
        view.obstacles, view.obstacles_steady = obstacles, 0
        self.broadcast(view.robot, {"type": "obstacles", "obstacles": obstacles})

    async def _refresh_gas_map(self, view: RobotView) -> None:
        if len(view.gas_samples) < GAS_MAP_MIN_READINGS:
            return
        view.gas_dirty = False
        samples = np.asarray(view.gas_samples, dtype=float)
        view.gas_map = await asyncio.to_thread(gas_map_of, samples)
        self.broadcast(view.robot, {"type": "gas_map", "gas_map": view.gas_map})

    def _track_goals(self, view: RobotView, goals: dict[str, Any]) -> None:
        """Find the navigate goal that drives each click goal, and its outcome.

        The executive queues a click for its ``goto_queue`` skill, which sends a navigate
        goal when it gets to it. A navigate goal is taken as the click's own once it
        starts while the active skill is a ``GotoQueue`` node, in the order of the clicks;
        one that had ended when first seen (a route's last goal, say) never is.
        """
        for goal_id, record in goals.items():
            if record.get("action") != "navigate":
                continue
            mine = next((g for g in view.goals if g.goal_id == goal_id), None)
            fresh = goal_id not in view.seen_goal_ids
            running = record.get("status") not in protocol.TERMINAL_STATES
            if mine is None and fresh and running and self._goto_active(view):
                mine = next((g for g in view.goals if g.state == "queued"), None)
                if mine is not None:
                    mine.goal_id, mine.state = goal_id, "driving"
                    self.broadcast(view.robot, {"type": "goal", "goal": mine.record()})
            view.seen_goal_ids.add(goal_id)
            if mine is not None:
                self._settle(view, mine, record)

    def _goto_active(self, view: RobotView) -> bool:
        skill = (view.status or {}).get("active_skill")
        return skill is not None and _node_type(view.tree, str(skill)) == "GotoQueue"

    def _settle(self, view: RobotView, goal: ClickGoal, record: dict[str, Any]) -> None:
        status = record.get("status")
        if status not in protocol.TERMINAL_STATES or goal.state not in ("queued", "driving"):
            return
        goal.state = "reached" if status == protocol.SUCCEEDED else "failed"
        if status != protocol.SUCCEEDED:
            goal.reason = str((record.get("result") or {}).get("reason", status))
        self.broadcast(view.robot, {"type": "goal", "goal": goal.record()})


GOTO_OUTCOMES: dict[str, tuple[str, tuple[str, ...]]] = {
    # journal event: (the click goal's state, the states it settles)
    "goto_reached": ("reached", ("queued", "driving")),
    "goto_skipped": ("failed", ("queued", "driving")),
    "goto_replaced": ("replaced", ("queued", "driving")),
    "goto_cancelled": ("cancelled", ("queued", "driving")),
    "goto_dropped": ("replaced", ("queued",)),  # detail.reason says replaced or cancelled
}


def _node_type(tree: dict[str, Any] | None, name: str) -> str | None:
    stack = [tree] if tree else []
    while stack:
        node = stack.pop()
        if node.get("name") == name:
            return node.get("type")
        stack.extend(node.get("children") or [])
    return None


def _clamp(value: Any, bound: float) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return 0.0
    if not math.isfinite(number):
        return 0.0
    return round(min(bound, max(-bound, number)), 4)


def world_and_map(info: dict[str, Any]) -> tuple[dict[str, Any], bytes]:
    """The world description for the page (map metadata only) and the map's PNG bytes.

    The map travels as ``{resolution, origin, width, height, encoding: png, data}``
    (base64 PNG, row 0 at the top, map_server grey levels); a ValueError names what is
    wrong with anything else.
    """
    raw = info.get("map")
    if not isinstance(raw, dict):
        raise ValueError("world_info's map is not the wire form {resolution, origin, ..., data}")
    if raw.get("encoding", "png") != "png":
        raise ValueError(f"map encoding '{raw.get('encoding')}' is not png")
    try:
        png = base64.b64decode(str(raw.get("data", "")), validate=True)
        resolution = float(raw["resolution"])
        origin = [float(v) for v in (list(raw["origin"]) + [0.0, 0.0, 0.0])[:3]]
    except (KeyError, TypeError, ValueError):
        raise ValueError("world_info's map lacks resolution, origin or base64 data") from None
    image = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_GRAYSCALE)
    if image is None or resolution <= 0:
        raise ValueError("world_info's map is not a readable PNG with a resolution")
    meta = {
        "resolution": resolution,
        "origin": origin,
        "height": int(image.shape[0]),
        "width": int(image.shape[1]),
        "view": _known_view(image, resolution, origin),
    }
    world = {k: v for k, v in info.items() if k not in ("v", "map")}
    return {**world, "map": meta}, png


def _known_view(image: np.ndarray, resolution: float, origin: list[float]) -> list[float]:
    """``[xmin, xmax, ymin, ymax]`` of the known part of the map, with a margin: the page
    fits this, not the whole image (maps are mostly unknown border)."""
    rows, cols = np.nonzero(image != UNKNOWN_GREY)
    height, width = image.shape
    if rows.size == 0:
        rows, cols = np.array([0, height - 1]), np.array([0, width - 1])
    x0, y0 = origin[0], origin[1]
    view = [
        x0 + cols.min() * resolution - VIEW_MARGIN_M,
        x0 + (cols.max() + 1) * resolution + VIEW_MARGIN_M,
        y0 + (height - rows.max() - 1) * resolution - VIEW_MARGIN_M,
        y0 + (height - rows.min()) * resolution + VIEW_MARGIN_M,
    ]
    return [round(float(v), 3) for v in view]


def png_to_jpeg(png: bytes) -> bytes:
    """Camera frames go to the page as JPEG: a tenth of the PNG's bytes per frame."""
    image = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise ValueError("the camera frame is not a readable image")
    ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise ValueError("cannot encode the camera frame")
    return jpeg.tobytes()


def gas_map_of(samples: np.ndarray) -> dict[str, Any]:
    """Kernel DM+V of the readings so far: the mean grid and the source estimate."""
    from eva_missions.perception.gas_map import GasMapParams, KernelDMV

    lo = samples[:, :2].min(axis=0) - GAS_MAP_MARGIN_M
    hi = samples[:, :2].max(axis=0) + GAS_MAP_MARGIN_M
    mapper = KernelDMV((lo[0], hi[0], lo[1], hi[1]), GasMapParams())
    mapper.add_many(samples[:, :2], samples[:, 2])
    gas_map = mapper.compute()
    source = gas_map.source_estimate()
    return {
        "bounds": [round(float(v), 3) for v in gas_map.bounds],
        "cell": float(gas_map.cell),
        "mean": np.round(gas_map.mean, 2).tolist(),  # rows from the minimum y up
        "max": round(float(gas_map.mean.max()), 3),
        "source": None
        if source is None
        else [round(float(source.x), 3), round(float(source.y), 3)],
        "readings": int(gas_map.n_readings),
    }
