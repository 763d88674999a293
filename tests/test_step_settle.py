"""A lockstep step is answered before the work its answer does not need (Driver.settle,
docs/drivers.md): the simulator puts a scan into its costmap only when the navigator is
next used or ``settle()`` is called, with the same results either way; the server answers
``srv/step`` and then settles, and handles no other request before it has."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from conftest import VG12

from eva_backend.server import BackendServer
from eva_missions.backend import Backend
from eva_missions.protocol import Keys
from eva_missions.transport.rpc import RpcClient
from eva_missions.transport.session import free_loopback_endpoint, open_session
from sim_backend.driver import SimDriver
from sim_backend.geometry import Obstacle
from sim_backend.simulator import Simulation
from sim_backend.world import load_world

SETTLE_S = 1.0  # how long the slow driver below takes to settle: far longer than a step
KEYS = Keys("eva")

# Boxes all around the start, each seen by the LiDAR only while the robot faces it.
RING = [
    Obstacle("box", (1.2 * np.cos(a), 1.2 * np.sin(a)), size=(0.2, 0.2))
    for a in np.linspace(0.0, 2 * np.pi, 6, endpoint=False)
]


def _spinning(settle_each_step: bool) -> Simulation:
    """A robot turning on the spot under teleop (which does not use the navigator), for
    3 s: 15 scans, each of another part of the ring."""
    world = load_world(VG12)
    world.obstacles = list(RING)
    sim = Simulation(world, seed=3)
    sim.set_takeover(True)
    for _ in range(30):
        sim.teleop(0.0, 1.5)
        sim.step(0.1)
        if settle_each_step:
            sim.settle()
    return sim


def test_scans_not_yet_settled_reach_the_costmap_as_settled_ones_do() -> None:
    eager, lazy = _spinning(True), _spinning(False)
    seen = eager.navigator.costmap.dynamic
    # Scans from all around went in: boxes on several sides are in the dynamic layer.
    marked = [bool(seen[_cells_near(eager, ob.center)].any()) for ob in RING]
    assert sum(marked) >= 3, marked
    # Reading the navigator settled the lazy one: no scan was lost or taken twice.
    assert np.array_equal(lazy.navigator.costmap.dynamic, seen)
    assert lazy.navigator.costmap.revision == eager.navigator.costmap.revision
    assert lazy.truth == eager.truth and lazy.estimated_pose == eager.estimated_pose


def _cells_near(sim: Simulation, xy: tuple[float, float]) -> tuple[slice, slice]:
    grid = sim.world.grid
    ix, iy = grid.world_to_cell(*xy)
    r = int(round(0.2 / grid.resolution))
    return slice(max(int(iy) - r, 0), int(iy) + r + 1), slice(max(int(ix) - r, 0), int(ix) + r + 1)


class _SlowSettling(SimDriver):
    """The simulator's driver, whose settle takes SETTLE_S and notes when it ended
    (or fails, with ``broken``)."""

    def __init__(self) -> None:
        super().__init__(Simulation(load_world(VG12), seed=0))
        self.settled_at: list[float] = []
        self.broken = False

    def settle(self) -> None:
        if self.broken:
            raise RuntimeError("a bug in settle")
        time.sleep(SETTLE_S)
        super().settle()
        self.settled_at.append(time.monotonic())


@pytest.fixture
def served() -> Iterator[tuple[_SlowSettling, RpcClient]]:
    # What the server's warm-up thread imports (scipy: a quarter of a second, holding the
    # GIL), imported now: the server's first answers are then not slowed by it here.
    import scipy.sparse.csgraph  # noqa: F401

    endpoint = free_loopback_endpoint()
    driver = _SlowSettling()
    with open_session(listen=[endpoint]) as server_session:
        server = BackendServer(driver, server_session)  # lockstep
        thread = threading.Thread(target=server.run, name="server")
        thread.start()
        try:
            with open_session(connect=[endpoint], fast_retry=True) as client_session:
                backend = Backend(client_session, call_timeout_s=5.0)
                backend.connect(10.0)  # until it serves
                try:
                    yield driver, backend.rpc
                finally:
                    backend.close()
        finally:
            server.stop()
            thread.join(5.0)
    assert not thread.is_alive()


def test_the_server_answers_a_step_before_it_settles(served: Any) -> None:
    driver, client = served
    started = time.monotonic()
    answer = client.call(KEYS.service("step"), {"dt": 0.2})
    answered = time.monotonic()
    assert answer["t"] == pytest.approx(0.2)
    assert answered - started < SETTLE_S / 2  # the settle was still to come
    state = client.call(KEYS.service("state"), {})
    # The next request waited for the settle: nothing is served from an unsettled robot.
    assert len(driver.settled_at) == 1 and time.monotonic() >= driver.settled_at[0]
    assert driver.settled_at[0] - started >= SETTLE_S
    assert state["t"] == pytest.approx(0.2)


def test_a_failing_settle_is_logged_and_the_server_goes_on(
    served: Any, caplog: pytest.LogCaptureFixture
) -> None:
    driver, client = served
    driver.broken = True
    with caplog.at_level(logging.ERROR, logger="eva.backend"):
        answer = client.call(KEYS.service("step"), {"dt": 0.1})
        state = client.call(KEYS.service("state"), {})
    assert answer["t"] == pytest.approx(0.1) and state["t"] == pytest.approx(0.1)
    assert "settle after srv/step failed" in caplog.text
