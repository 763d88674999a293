"""Follow a free-running backend's clock, and wait for it to reach a time."""

from __future__ import annotations

import math
import threading
import time

EPSILON_S = 1e-9  # a clock reading this close below a target has reached it


class ClockWatch:
    """The latest time heard on a backend's clock, and a wait for a time to come.

    Zenoh's callback thread calls :meth:`heard` with each sample (the simulator publishes
    its clock at 20 Hz). A waiter is woken only when the time it waits for has come, or
    by :meth:`nudge` (a liveliness change), not by every sample: an executive idle at the
    dock, advancing several seconds a tick, would otherwise wake twenty times a second.
    The callback only stores the time and sets an event.
    """

    def __init__(self) -> None:
        self._event = threading.Event()
        self._target = math.inf  # what the waiter waits for (inf: nobody waits)
        self.latest: float | None = None  # backend seconds; None: nothing heard yet
        self.heard_at = -math.inf  # time.monotonic() when the latest sample came

    def heard(self, t: float) -> None:
        """A clock sample (zenoh's callback thread)."""
        self.latest = t
        self.heard_at = time.monotonic()
        if t >= self._target:
            self._event.set()

    def nudge(self) -> None:
        """Wake the waiter now, to look at something else (a liveliness change)."""
        self._event.set()

    def forget(self) -> None:
        """Drop what was heard: the next wait needs a sample that comes after this."""
        self.latest = None

    def reached(self, target: float) -> bool:
        return self.latest is not None and self.latest >= target - EPSILON_S

    def wait_for(self, target: float, timeout_s: float) -> bool:
        """True once the clock reads ``target``; False after ``timeout_s`` wall seconds,
        or at a nudge, without it."""
        # The target first, then the event cleared, then the clock read: a sample that
        # comes after the read finds the target set and wakes the wait.
        self._target = target - EPSILON_S
        self._event.clear()
        try:
            if self.reached(target):
                return True
            self._event.wait(max(timeout_s, 0.0))
            return self.reached(target)
        finally:
            self._target = math.inf
