"""In-memory operator channel: questions a mission asks and the answers an operator gives.

An ``ask_operator`` failure policy calls :meth:`OperatorChannel.ask` and polls every tick;
the operator answers with ``eva answer`` or over Zenoh (the executive wires those to
:meth:`OperatorChannel.answer`). The channel only stores questions and answers: timeouts
are measured by the asking node on the backend's clock, which then closes the question
with its default answer. Thread-safe, because answers arrive on transport threads.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

ANSWERS = ("retry", "skip", "abort")


@dataclass
class Question:
    """One question: ``answer`` is None while it is open; ``how`` says who closed it."""

    qid: str
    question: str
    options: tuple[str, ...]
    timeout: float | None
    default: str
    node: str
    answer: str | None = None
    how: str | None = None  # "operator" | "timeout" | "cancelled"
    extra: dict[str, Any] = field(default_factory=dict)
    seen_t: float | None = None  # sim time its node last polled it (None: never yet)
    deadline_t: float | None = None  # sim time its default is taken, as of that poll

    @property
    def open(self) -> bool:
        return self.answer is None and self.how is None

    def listening(self, now: float, slack: float) -> bool:
        """True when its node polled it within ``slack`` sim seconds of ``now``: an answer
        given now is taken at once (a node held by a guard, a pause or teleop does not
        poll, and would only see the answer when it runs again)."""
        return self.seen_t is not None and now - self.seen_t <= slack

    def status(self, now: float) -> dict[str, Any]:
        """What an operator needs to answer it: the question, options, default, deadline."""
        remaining = None if self.deadline_t is None else max(self.deadline_t - now, 0.0)
        return {
            "qid": self.qid,
            "question": self.question,
            "options": list(self.options),
            "default": self.default,
            "node": self.node,
            "timeout_s": self.timeout,
            "deadline_t": None if self.deadline_t is None else round(self.deadline_t, 3),
            "remaining_s": None if remaining is None else round(remaining, 1),
        }

    def to_record(self) -> dict[str, Any]:
        return {
            "qid": self.qid,
            "question": self.question,
            "options": list(self.options),
            "timeout": self.timeout,
            "default": self.default,
            "node": self.node,
            "answer": self.answer,
            "how": self.how,
        }


class OperatorChannel:
    """Questions by id (``q1``, ``q2``...), in the order they were asked."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._questions: dict[str, Question] = {}
        self._count = 0
        self.listeners: list[Callable[[Question], None]] = []  # called on ask and on close

    def ask(
        self,
        question: str,
        options: tuple[str, ...] | list[str] = ANSWERS,
        timeout: float | None = None,
        default: str = "abort",
        node: str = "",
    ) -> str:
        """Open a question; returns its id."""
        with self._lock:
            self._count += 1
            qid = f"q{self._count}"
            record = Question(qid, question, tuple(options), timeout, default, node)
            self._questions[qid] = record
        self._notify(record)
        return qid

    def answer(self, qid: str | None, text: str) -> Question:
        """Answer question ``qid`` (None: the oldest open one).

        Raises KeyError when there is no such open question and ValueError when ``text``
        is not one of its options.
        """
        with self._lock:
            record = self._find_open(qid)
            choice = text.strip().lower()
            if choice not in record.options:
                raise ValueError(f"answer '{text}' is not one of {', '.join(record.options)}")
            record.answer, record.how = choice, "operator"
        self._notify(record)
        return record

    def close(self, qid: str, answer: str | None, how: str) -> None:
        """Close an open question without the operator (timeout -> default, or cancelled)."""
        with self._lock:
            record = self._questions.get(qid)
            if record is None or not record.open:
                return
            record.answer, record.how = answer, how
        self._notify(record)

    def poll(self, qid: str, now: float | None = None, deadline: float | None = None) -> str | None:
        """The answer to ``qid`` once given (by the operator or by ``close``), else None.

        ``now`` (sim time) marks the question as listened to; ``deadline``: when its
        default will be taken (both shown in the mission's status).
        """
        with self._lock:
            record = self._questions.get(qid)
            if record is None:
                return None
            if now is not None:
                record.seen_t, record.deadline_t = now, deadline
            return record.answer

    def find_open(self, qid: str | None) -> Question:
        """The open question ``qid`` (None: the oldest); KeyError when there is none."""
        with self._lock:
            return self._find_open(qid)

    def questions(self, open_only: bool = True) -> list[Question]:
        with self._lock:
            return [q for q in self._questions.values() if q.open or not open_only]

    def _find_open(self, qid: str | None) -> Question:
        if qid is None:
            for record in self._questions.values():
                if record.open:
                    return record
            raise KeyError("no open question")
        found = self._questions.get(qid)
        if found is None or not found.open:
            raise KeyError(f"no open question '{qid}'")
        return found

    def _notify(self, record: Question) -> None:
        for listener in list(self.listeners):
            listener(record)
