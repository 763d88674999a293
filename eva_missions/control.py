"""The executive's side of Zenoh: pause, resume, cancel, status, answers, live tree.

Queryables under ``eva/<robot>/mission/``: ``pause``, ``resume``, ``cancel``,
``status``, ``answer`` (``{text, qid?}``), ``capture`` (save a camera frame) and
``goto`` (``{goal: [x, y, yaw?]}``, appended to the blackboard list ``goto_goals``).
Publications: ``tree`` (the tree with node states, at every change and each second),
``status`` (1 Hz) and ``question`` (each new operator question). A liveliness token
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

COMMANDS = ("pause", "resume", "cancel", "status", "answer", "goto", "capture")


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

    def publish_tree(self, tree: dict[str, Any]) -> None:
        self._tree.put(protocol.encode({"tree": tree}))

    def publish_status(self, status: dict[str, Any]) -> None:
        self._status.put(protocol.encode(status))

    def publish_question(self, question: dict[str, Any]) -> None:
        self._question.put(protocol.encode(question))

    def close(self) -> None:
        self.inbox.close()
        entities: tuple[Declared, ...] = (self._tree, self._status, self._question, self._token)
        for entity in entities:
            entity.undeclare()
