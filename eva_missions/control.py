"""The executive's side of Zenoh: pause, resume, cancel, status, answers, live tree.

Queryables under ``eva/<robot>/mission/``: ``pause``, ``resume``, ``cancel``,
``status``, ``answer`` (``{text, qid?}``), ``capture`` (save a camera frame),
``goto`` (``{goal: [x, y, yaw?], replace?}``, appended to the blackboard list
``goto_goals``; ``replace`` withdraws the goals sent before) and ``goto_cancel`` (withdraw
every goto goal, the one being driven too). Publications: ``tree`` (the tree with node
states, at every change and each second), ``status`` (1 Hz), ``question`` (each new
operator question) and ``event`` (each journal event as it is recorded, while anyone
subscribes; never blocking: dropped under congestion). A liveliness token
``mission/alive`` says an executive runs; operator tools publish ``heartbeat``, and any
command or heartbeat counts as contact with the operator side (``comms_age``).
Callbacks only enqueue; the executive applies commands between ticks.
"""

from __future__ import annotations

from typing import Any

import zenoh

from eva_missions import protocol
from eva_missions.protocol import Keys
from eva_missions.transport.rpc import Declared, Inbox, reply, reply_error, request_of

COMMANDS = ("pause", "resume", "cancel", "status", "answer", "goto", "goto_cancel", "capture")


class ControlServer:
    def __init__(self, session: zenoh.Session, robot: str) -> None:
        self.keys = Keys(robot)
        self.inbox = Inbox(session)
        for command in COMMANDS:
            self.inbox.serve(command, self.keys.mission(command))
        # operator stations (eva monitor, eva teleop) say they are there
        self.inbox.listen("heartbeat", self.keys.mission("heartbeat"))
        self._tree = session.declare_publisher(self.keys.mission("tree"))
        self._status = session.declare_publisher(self.keys.mission("status"))
        self._question = session.declare_publisher(self.keys.mission("question"))
        self._event = session.declare_publisher(
            self.keys.mission("event"), congestion_control=zenoh.CongestionControl.DROP
        )
        self.event_listeners = False  # whether anyone subscribes to mission/event
        self.events_failed = 0  # puts that raised (the session is gone): never the mission's
        self._event_matching = self._event.declare_matching_listener(self._on_event_matching)
        self._token = session.liveliness().declare_token(self.keys.executive_alive)

    def pending(self) -> list[tuple[str, zenoh.Query, dict[str, Any]]]:
        """Commands received since the last call: ``(name, query, request)``."""
        items = []
        for name, query in self.inbox.drain():
            try:
                items.append((name, query, request_of(query)))
            except protocol.ProtocolError as exc:
                reply_error(query, f"bad request: {exc}")
        return items

    @staticmethod
    def answer(query: zenoh.Query, message: dict[str, Any]) -> None:
        reply(query, message)

    @staticmethod
    def refuse(query: zenoh.Query, message: str) -> None:
        reply_error(query, message)

    def publish_tree(self, message: bytes) -> None:
        """The tree topic's message, encoded (eva_missions.tree_wire.TreeMessages)."""
        self._tree.put(message)

    def publish_status(self, status: dict[str, Any]) -> None:
        self._status.put(protocol.encode(status))

    def publish_question(self, question: dict[str, Any]) -> None:
        self._question.put(protocol.encode(question))

    def _on_event_matching(self, status: zenoh.MatchingStatus) -> None:
        self.event_listeners = bool(status.matching)

    def publish_event(self, line: str) -> None:
        """Publish one journal event (its journal line, ``{"t": ...}`` and a newline) on
        ``mission/event`` as ``{v, t, type, node, detail}``. Free while nobody subscribes;
        never raises and never blocks (zenoh drops it under congestion), so that a
        mission never waits for, or fails with, an operator's link."""
        if not self.event_listeners:
            return
        try:
            self._event.put(f'{{"v": {protocol.SCHEMA_VERSION}, {line[1:]}')
        except Exception:  # noqa: BLE001 - zenoh's ZError once the session is closed
            self.events_failed += 1

    def close(self) -> None:
        self.inbox.close()
        entities: tuple[Declared, ...] = (
            self._event_matching,
            self._tree,
            self._status,
            self._question,
            self._event,
            self._token,
        )
        for entity in entities:
            entity.undeclare()
