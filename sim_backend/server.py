"""Serves a Simulation over Zenoh with the protocol of ``eva_missions.protocol``.

Lockstep mode (``speed=None``, the command line's ``--speed max``): time advances only
when a client asks for a ``step``, so a run is deterministic and as fast as the client.
Free-running mode (``speed=X``): the loop advances time at X times the wall clock and
publishes the clock; clients wait on it.

All zenoh callbacks only enqueue; this one thread owns the simulation.
"""

from __future__ import annotations

import json
import math
import threading
import time
from pathlib import Path
from typing import Any

import zenoh

from eva_missions import protocol
from eva_missions.protocol import Keys
from eva_missions.transport.rpc import Inbox, reply, reply_bytes, reply_error, request_of
from sim_backend.perception_service import PerceptionService
from sim_backend.simulator import STEP_S, Simulation, json_ranges

MAX_STEP_REQUEST_S = 10.0


class SimServer:
    def __init__(
        self,
        sim: Simulation,
        session: zenoh.Session,
        robot: str = protocol.DEFAULT_ROBOT,
        speed: float | None = None,
        truth_path: Path | None = None,
    ) -> None:
        self.sim = sim
        self.session = session
        self.keys = Keys(robot)
        self.speed = speed
        self.truth_path = truth_path
        self.perception = PerceptionService(sim)
        self.inbox = Inbox(session)
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._token: Any = None
        self.stop_event = threading.Event()

    # -- set-up ---------------------------------------------------------------------------
    def _declare(self) -> None:
        k = self.keys
        for name in (
            "state",
            "step",
            "world_info",
            "camera/rgb",
            "camera/ir",
            "kidnap",
            "perception",
            "view_poses",
        ):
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
        for detector in self.sim.world.gas_detectors:
            self._publishers[f"site:{detector.id}"] = self.session.declare_publisher(
                protocol.site_gas_key(detector.id)
            )
        self._token = self.session.liveliness().declare_token(k.alive)

    def close(self) -> None:
        self.inbox.close()
        for publisher in self._publishers.values():
            publisher.undeclare()
        self._publishers.clear()
        if self._token is not None:
            self._token.undeclare()
            self._token = None
        self.write_truth()

    def write_truth(self) -> None:
        if self.truth_path is not None:
            self.truth_path.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.truth_path.with_suffix(".tmp")
            tmp.write_text(json.dumps(self.sim.truth_record()))
            tmp.replace(self.truth_path)

    # -- loop -------------------------------------------------------------------------------
    def run(self) -> None:
        self._declare()
        try:
            if self.speed is None:
                self._run_lockstep()
            else:
                self._run_free(self.speed)
        finally:
            self.close()

    def _run_lockstep(self) -> None:
        while not self.stop_event.is_set():
            item = self.inbox.get(0.1)
            if item is not None:
                self._handle(*item)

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
                self.sim.step(STEP_S)
                self._flush()
                next_step += period
                if time.monotonic() - next_step > 1.0:  # fell behind: don't try to catch up
                    next_step = time.monotonic()

    def _flush(self) -> None:
        for kind, message in self.sim.outbox:
            publisher = self._publishers.get(kind)
            if publisher is None or not publisher.matching_status.matching:
                continue  # nobody listens: skip the encoding
            if kind == "scan":
                message = {**message, "ranges": json_ranges(message["ranges"])}
            publisher.put(protocol.encode(message))
        self.sim.outbox.clear()
        self._publishers["clock"].put(protocol.encode({"t": self.sim.t}))

    # -- handlers ---------------------------------------------------------------------------
    def _handle(self, name: str, item: Any) -> None:
        try:
            if name == "cmd_vel":
                msg = protocol.decode(item.payload.to_bytes())
                self.sim.teleop(float(msg.get("linear", 0.0)), float(msg.get("angular", 0.0)))
            elif name == "takeover":
                self.sim.set_takeover(bool(protocol.decode(item.payload.to_bytes()).get("active")))
            elif name.startswith("srv:"):
                self._service(name[4:], item)
            elif name.startswith("act:"):
                _, action, part = name.split(":")
                self._action(action, part, item)
        except (protocol.ProtocolError, ValueError, TypeError, KeyError) as exc:
            if isinstance(item, zenoh.Query):
                reply_error(item, f"bad request: {exc}")

    def _service(self, name: str, query: zenoh.Query) -> None:
        request = request_of(query)
        sim = self.sim
        if name == "state":
            reply(query, sim.snapshot())
        elif name == "step":
            if self.speed is not None:
                reply_error(query, "backend is free-running; wait on its clock instead of stepping")
                return
            dt = float(request.get("dt", 0.1))
            if not 0 < dt <= MAX_STEP_REQUEST_S or not math.isfinite(dt):
                reply_error(query, f"dt must be in (0, {MAX_STEP_REQUEST_S}] seconds")
                return
            sim.step(dt)
            self._flush()
            reply(query, sim.snapshot())
        elif name == "world_info":
            reply(query, {**sim.world.describe(), "lockstep": self.speed is None, "t": sim.t})
        elif name in ("camera/rgb", "camera/ir"):
            from sim_backend import camera  # rendering is only loaded when asked for

            image = (
                camera.render_rgb(sim.world.grid, sim.world.obstacles, sim.body.pose)
                if name == "camera/rgb"
                else camera.render_ir(
                    sim.world.grid, sim.world.obstacles, sim.world.gas_leaks, sim.body.pose
                )
            )
            meta = {
                "v": protocol.SCHEMA_VERSION,
                "t": sim.t,
                "pose": list(sim.estimated_pose),
                "width": int(image.shape[1]),
                "height": int(image.shape[0]),
                "hfov_deg": sim.spec.camera_hfov_deg,
            }
            reply_bytes(query, camera.encode_png(image), meta)
        elif name == "kidnap":
            pose = request.get("pose")
            sim.kidnap((float(pose[0]), float(pose[1]), float(pose[2]) if len(pose) > 2 else 0.0))
            reply(query, {"ok": True})
        elif name == "perception":
            reply(query, self.perception.handle(request))
        elif name == "view_poses":
            from sim_backend.viewpoints import view_poses_reply

            reply(query, view_poses_reply(sim, request))

    def _action(self, action: str, part: str, query: zenoh.Query) -> None:
        request = request_of(query)
        goal_id = str(request.get("goal_id", ""))
        if part == "send_goal":
            reason = self.sim.send_goal(goal_id, action, dict(request.get("goal", {})))
            reply(query, {"goal_id": goal_id, "accepted": reason is None, "reason": reason})
        elif part == "cancel":
            reply(query, {"goal_id": goal_id, "canceled": self.sim.cancel_goal(goal_id)})
        elif part == "result":
            goal = self.sim.goals.get(goal_id)
            reply(query, {"goal_id": goal_id, **(goal.record() if goal else {"status": "unknown"})})
