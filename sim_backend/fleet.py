"""Several robots in one world: one process, one zenoh session, one backend per robot.

A fleet world (``robots:`` in the world file) is simulated by one :class:`Fleet`: a
:class:`~sim_backend.simulator.Simulation` per robot (its own body, odometry, LiDAR,
localisation, navigator, battery, goals), stepped together one physics step at a time,
and the state they share: the gas field (one plume, each robot's detector a sensor of
its own), the platform's mounted detectors (relayed by the first robot's backend only,
so each reading is published once), and where every robot truly is.

What robots see of each other comes from the ground truth of the simulation and goes
only into their simulated sensors, as a real robot's LiDAR sees another robot:

* each robot's LiDAR (and camera) sees the others as boxes of the robot's footprint,
  ``ROBOT_HEIGHT`` tall, where they stand at the moment of the scan; the costmap marks
  them like any obstacle the LiDAR sees, so the planner goes around them and clears
  them when they have moved on;
* a step that would make two footprints overlap is refused (the robot stops, as at a
  wall) and counted as a robot-robot collision: once per contact (the pair is in
  contact until the footprints are ``CONTACT_RELEASE_M`` apart again), in the robots'
  ``robot_collisions`` and as an event in ``robot_collisions`` of the truth file.

Every robot is served by its own :class:`~eva_backend.server.BackendServer` under
``eva/<name>/...``. The servers share one loop (:class:`FleetLoop`): it answers the
requests of every robot and, every ``STEP_S / speed`` wall seconds, steps the fleet
and lets each server poll goals, run its dead-men and publish. Free-running only:
lockstep (``--speed max``, time advances on ``srv/step``) needs one robot, since the
``step`` of one robot's executive would move the others' time too; a fleet world run
for one robot (``--robot NAME``) may run lockstep.
"""

from __future__ import annotations

import json
import queue
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from eva_backend.server import STEP_S, BackendServer
from eva_missions.robot import WAFFLE_PI, RobotSpec
from eva_missions.transport.rpc import Inbox
from sim_backend.driver import SimDriver
from sim_backend.footprint import overlap
from sim_backend.gas import GasField
from sim_backend.geometry import Obstacle
from sim_backend.simulator import STEP_S as SIM_STEP_S
from sim_backend.simulator import Simulation
from sim_backend.world import World, WorldError

# TurtleBot3 Waffle Pi: 141 mm tall with its LDS-01 on top, above the LiDAR plane (0.13 m).
ROBOT_HEIGHT = 0.141
ROBOT_COLOR = (60, 60, 70)
ROBOT_REFLECTIVITY = 0.5  # dark plastic and the LiDAR head: a matte, middling target
CONTACT_RELEASE_M = 0.02  # a pair in contact is apart again beyond this gap
LOCKSTEP_NEEDS_ONE = "lockstep needs one robot; use --speed"


class Fleet:
    """The robots ``names`` of ``world`` (a world with ``robots:``) in one simulation."""

    def __init__(
        self,
        world: World,
        names: Sequence[str] | None = None,
        seed: int = 0,
        spec: RobotSpec = WAFFLE_PI,
    ) -> None:
        if not world.robots:
            raise WorldError(f"{world.path}: not a fleet world (it has no 'robots:')")
        self.world = world
        self.spec = spec
        self.names = list(names) if names else world.robot_names
        if len(set(self.names)) != len(self.names):
            raise WorldError(f"{world.path}: a robot is named twice in {', '.join(self.names)}")
        # one gas field for all: a stream of its own, apart from every robot's
        self.gas = GasField(world.gas_leaks, np.random.default_rng([seed, 1 << 20]))
        self.sims: dict[str, Simulation] = {}
        for name in self.names:
            robot_world = world.for_robot(name)  # WorldError for a name not in the world
            index = world.robot_names.index(name)
            sim = Simulation(robot_world, seed=[seed, index], gas=self.gas)
            sim.gas_sensor = f"robot:{name}"
            sim.site_detectors = name == self.names[0]
            sim.others = self._others_of(name)
            sim.body.blocked_by = self._blocker_of(name)
            self.sims[name] = sim
        self.contacts: dict[str, int] = dict.fromkeys(self.names, 0)
        self.events: list[dict[str, Any]] = []
        self._touching: set[tuple[str, str]] = set()

    @property
    def t(self) -> float:
        return next(iter(self.sims.values())).t

    def step(self, duration: float) -> None:
        """Advance every robot by ``duration`` seconds, one physics step at a time."""
        for _ in range(max(1, round(duration / SIM_STEP_S))):
            for sim in self.sims.values():
                sim.substep()
            self._release_contacts()

    # -- robots as seen by robots --------------------------------------------------------
    def _others_of(self, name: str) -> Any:
        def others() -> list[Obstacle]:
            return [self._as_obstacle(sim) for other, sim in self.sims.items() if other != name]

        return others

    def _as_obstacle(self, sim: Simulation) -> Obstacle:
        x, y, yaw = sim.body.pose
        return Obstacle(
            shape="box",
            center=(x, y),
            size=(self.spec.length, self.spec.width),
            yaw=yaw,
            height=ROBOT_HEIGHT,
            color=ROBOT_COLOR,
            reflectivity=ROBOT_REFLECTIVITY,
        )

    # -- robot-robot contacts -------------------------------------------------------------
    def _blocker_of(self, name: str) -> Any:
        def blocked(pose: tuple[float, float, float]) -> bool:
            for other, sim in self.sims.items():
                if other != name and overlap(pose, sim.body.pose, self.spec):
                    self._contact(name, other)
                    return True
            return False

        return blocked

    def _contact(self, mover: str, other: str) -> None:
        pair = (min(mover, other), max(mover, other))
        if pair in self._touching:
            return  # the same contact, still going on
        self._touching.add(pair)
        for name in pair:
            self.contacts[name] += 1
        self.events.append(
            {
                "t": self.sims[mover].t,
                "robots": [mover, other],  # the one whose step was refused first
                "positions": {
                    n: [round(v, 4) for v in self.sims[n].body.pose] for n in (mover, other)
                },
            }
        )

    def _release_contacts(self) -> None:
        for pair in list(self._touching):
            a, b = (self.sims[n].body.pose for n in pair)
            if not overlap(a, b, self.spec, margin=CONTACT_RELEASE_M):
                self._touching.discard(pair)

    # -- ground truth ---------------------------------------------------------------------
    def truth_record(self) -> dict[str, Any]:
        """``{world, sim_time_s, robots: {name: <single-robot record, robot_collisions>},
        robot_collisions: [{t, robots: [a, b], positions: {a: [x, y, yaw], b: ...}}]}``."""
        return {
            "world": self.world.name,
            "sim_time_s": self.t,
            "robots": {
                name: {**sim.truth_record(), "robot_collisions": self.contacts[name]}
                for name, sim in self.sims.items()
            },
            "robot_collisions": list(self.events),
        }

    def write_truth(self, path: Path | None) -> None:
        if path is None:
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.truth_record()))
        tmp.replace(path)


class FleetDriver(SimDriver):
    """One robot of a fleet as a driver of the SDK. Its time passes with the fleet's:
    ``advance`` only hands over what the robot's simulation produced, except for the
    one robot of a lockstep fleet, whose ``srv/step`` steps the fleet."""

    def __init__(
        self, fleet: Fleet, name: str, test_services: bool = False, sdk_motion: bool = False
    ) -> None:
        super().__init__(fleet.sims[name], None, test_services, sdk_motion)
        self.fleet = fleet
        self.name = name
        self.steps_fleet = False

    def advance(self, dt: float) -> None:
        if self.steps_fleet:
            self.fleet.step(dt)
        self._drain_outbox()

    def close(self) -> None:
        """The fleet writes the truth of all robots (``Fleet.write_truth``)."""


class _WakingQueue(queue.SimpleQueue[tuple[str, Any]]):
    def __init__(self, wake: threading.Event) -> None:
        super().__init__()
        self._wake = wake

    def put(self, item: tuple[str, Any], block: bool = True, timeout: float | None = None) -> None:
        super().put(item, block, timeout)
        self._wake.set()


class _WakingInbox(Inbox):
    """A server's inbox that also wakes the fleet's one loop."""

    def __init__(self, session: zenoh.Session, wake: threading.Event) -> None:
        super().__init__(session)
        self._queue = _WakingQueue(wake)


class FleetLoop:
    """The fleet's backends, free-running at ``speed`` times real time in one loop."""

    def __init__(
        self,
        fleet: Fleet,
        drivers: Sequence[FleetDriver],
        session: zenoh.Session,
        speed: float,
    ) -> None:
        self.fleet = fleet
        self.speed = speed
        self.wake = threading.Event()
        self.stop_event = threading.Event()
        self.servers = [
            BackendServer(d, session, d.name, speed, inbox=_WakingInbox(session, self.wake))
            for d in drivers
        ]

    def stop(self) -> None:
        self.stop_event.set()
        self.wake.set()

    def run(self) -> None:
        started: list[BackendServer] = []
        try:
            for server in self.servers:
                server.start()
                started.append(server)
            self._loop()
        finally:
            for server in started:
                try:
                    server.close()
                except Exception:  # noqa: BLE001 - the other robots still close
                    import logging

                    logging.getLogger("eva.sim").exception("closing %s", server.keys.robot)

    def _loop(self) -> None:
        period = STEP_S / self.speed
        next_step = time.monotonic()
        while not self.stop_event.is_set():
            remaining = next_step - time.monotonic()
            if remaining > 0:
                self.wake.wait(remaining)
            self.wake.clear()
            handled = [server.handle_pending() for server in self.servers]
            if any(handled) or self.stop_event.is_set():
                continue  # requests first; the step comes when the queue is empty
            if time.monotonic() >= next_step:
                self.fleet.step(STEP_S)
                for server in self.servers:
                    server.advance(STEP_S)
                next_step += period
                if time.monotonic() - next_step > 1.0:  # fell behind: don't try to catch up
                    next_step = time.monotonic()


def check_fleet_speed(names: Sequence[str], speed: float | None) -> None:
    """Lockstep with several robots is refused (ValueError, one line)."""
    if speed is None and len(names) > 1:
        raise ValueError(
            f"{LOCKSTEP_NEEDS_ONE} X (this world runs {len(names)} robots: "
            f"{', '.join(names)}; or --robot NAME for one)"
        )
