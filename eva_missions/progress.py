"""The one-line progress display of long operations: on a terminal only, quiet in CI logs."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from typing import IO, TYPE_CHECKING, Any, TypeVar

from eva_missions.language.errors import printable

if TYPE_CHECKING:
    from eva_missions.context import LogSink
    from eva_missions.executive import Executive

_R = TypeVar("_R")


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
        questions = executive.open_questions()
        if questions:  # an operator waits to be asked: say so first, it is what matters
            q = questions[0]
            line = (
                f"t={t - executive.started_t:7.1f}s  QUESTION {q['qid']}: {q['question']} "
                f"[{'/'.join(q['options'])}] default {q['default']}"
                + (f" in {q['remaining_s']:.0f} s" if q["remaining_s"] is not None else "")
            )
        # skill names and feedback come from the mission: escaped, never raw to the terminal
        self.stream.write("\r" + printable(line)[:120].ljust(120))
        self.stream.flush()


def finish_line(stream: IO[str], message: str, clear: IO[str] | None = None) -> None:
    """The result line; control characters in it (a mission's name) are escaped.

    ``clear``: the stream the progress line was drawn on, if not ``stream`` (it is wiped).
    """
    for drawn in {id(s): s for s in (stream, clear) if s is not None}.values():
        if drawn.isatty():
            drawn.write("\r" + " " * 120 + "\r")
            drawn.flush()
    stream.write(printable(message) + "\n")
    stream.flush()


def log_printer(stream: IO[str], clear: IO[str] | None, start_t: Callable[[], float]) -> LogSink:
    """A ``ctx.log_sink`` that prints a mission's ``log`` lines on ``stream`` as
    ``[t=  12.3 s] warn  NODE: message`` (escaped), wiping the progress line on ``clear``.
    ``start_t()``: the sim time the mission started (times are shown from it)."""

    def sink(t: float, level: str, node: str, message: str) -> None:
        if clear is not None and clear.isatty():
            clear.write("\r" + " " * 120 + "\r")
            clear.flush()
        line = f"[t={t - start_t():7.1f} s] {level:<5} {node}: {message}"
        stream.write(printable(line) + "\n")
        stream.flush()

    return sink


def log_lines_wanted(environ: dict[str, str] | None = None) -> bool:
    """Log lines on the terminal unless in CI (``CI`` set, as CI services do) or
    ``EVA_LOG_LINES=0``; ``EVA_LOG_LINES=1`` forces them (in CI too)."""
    import os

    env = os.environ if environ is None else environ
    forced = env.get("EVA_LOG_LINES", "")
    if forced in ("0", "1"):
        return forced == "1"
    return not env.get("CI")


def _fmt(value: Any) -> str:
    return f"{value:.2f}" if isinstance(value, float) else str(value)


def progress_map(
    function: Callable[..., _R],
    argument_tuples: list[tuple[Any, ...]],
    jobs: int = 1,
    label: str = "runs",
) -> list[_R]:
    """``[function(*args) for args in argument_tuples]``, on ``jobs`` processes (spawned,
    never forked), with a rich progress bar on a terminal and nothing in CI logs."""
    import multiprocessing
    import sys

    from rich.progress import Progress

    def results() -> Iterator[_R]:
        if jobs > 1 and len(argument_tuples) > 1:
            ctx = multiprocessing.get_context("spawn")
            with ctx.Pool(min(jobs, len(argument_tuples))) as pool:
                yield from pool.imap(_star, [(function, a) for a in argument_tuples], chunksize=1)
        else:
            for args in argument_tuples:
                yield function(*args)

    if not sys.stderr.isatty():
        return list(results())
    out = []
    with Progress(transient=True) as bar:
        task = bar.add_task(label, total=len(argument_tuples))
        for result in results():
            out.append(result)
            bar.advance(task)
    return out


def _star(item: tuple[Callable[..., _R], tuple[Any, ...]]) -> _R:
    function, args = item
    return function(*args)


class WatchProgress:
    """``eva watch``'s status line: sim time, the background skill, the alarms."""

    def __init__(self, stream: IO[str], period_s: float = 0.5) -> None:
        self.stream = stream
        self.period_s = period_s
        self._last = -math.inf

    @classmethod
    def for_stream(cls, stream: IO[str]) -> WatchProgress | None:
        return cls(stream) if stream.isatty() else None

    def __call__(self, t: float, doing: str, alarms: int, queued: int) -> None:
        if t - self._last < self.period_s:
            return
        self._last = t
        line = f"t={t:7.1f}s  {doing:<40}  alarms={alarms} queued={queued}"
        self.stream.write("\r" + printable(line)[:120].ljust(120))
        self.stream.flush()
