"""The one-line progress display of long operations: on a terminal only, quiet in CI logs."""

from __future__ import annotations

import math
from typing import IO, TYPE_CHECKING, Any

if TYPE_CHECKING:
    from eva_missions.executive import Executive


class ProgressLine:
    """Rewrites one status line (``\\r``) at most every ``period_s`` of sim time."""

    def __init__(self, stream: IO[str], period_s: float = 0.5) -> None:
        self.stream = stream
        self.period_s = period_s
        self._last = -math.inf

    @classmethod
    def for_stream(cls, stream: IO[str]) -> ProgressLine | None:
        return cls(stream) if stream.isatty() else None

    def __call__(self, executive: Executive) -> None:
        t = executive.backend.time
        if t - self._last < self.period_s:
            return
        self._last = t
        ctx = executive.ctx
        skill = ctx.active_skill or "-"
        feedback = ctx.feedback.get(skill, {})
        details = " ".join(f"{k}={_fmt(v)}" for k, v in feedback.items())
        x, y, _ = executive.backend.pose
        line = f"t={t - executive.started_t:7.1f}s  {skill:<20} pose=({x:5.2f},{y:5.2f})  {details}"
        self.stream.write("\r" + line[:120].ljust(120))
        self.stream.flush()


def finish_line(stream: IO[str], message: str) -> None:
    if stream.isatty():
        stream.write("\r" + " " * 120 + "\r")
    stream.write(message + "\n")
    stream.flush()


def _fmt(value: Any) -> str:
    return f"{value:.2f}" if isinstance(value, float) else str(value)
