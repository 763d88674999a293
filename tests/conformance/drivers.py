"""Drivers under the conformance suite: one fixture per driver, every contract test runs
against each. A new driver is checked by adding one entry to ``DRIVERS``, or, from
outside the project, by naming its handle's factory in ``EVA_CONFORMANCE_DRIVER``
(``module:attribute``, importable on ``PYTHONPATH``): the suite then runs against that
driver alone (``docs/drivers.md``, "The conformance suite").

(Not a conftest.py: the tests' folders are not packages, and a second ``conftest``
module would shadow ``tests/conftest.py``. Test modules import these fixtures.)

Each entry is called with a fresh folder and starts the driver's backend as real
processes; it returns a handle with ``endpoint`` (its zenoh endpoint), ``robot`` and
``stop()``, optionally ``kill()`` (SIGKILL) and ``site`` (a :class:`Site`: the places on
its map the tests drive to; VG12's by default). Backends run free (real time or a small
speed factor) or in lockstep: the contract is stated in backend time, which the client's
``advance`` waits on (or steps) either way. A test of a capability the driver does not
declare is skipped with the capability named (``needs``).
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from conftest import VG12, SimProcess

DRIVER_ENV = "EVA_CONFORMANCE_DRIVER"


@dataclass(frozen=True)
class Site:
    """Places on a driver's map that the contract tests use (map frame, metres)."""

    home: tuple[float, float]  # where the robot starts: free, 0.4 m or more from walls
    free_spot: tuple[float, float]  # free, 0.4 m or more from walls, 1-4 m from home
    in_a_wall: tuple[float, float]  # in an occupied cell
    circle_center: tuple[float, float]  # free 0.9 m around: a circle of 0.5 m fits


VG12_SITE = Site(
    home=(0.0, 0.0),
    free_spot=(1.0, -2.3),  # a route checkpoint of vg12
    in_a_wall=(-1.525, 0.875),
    circle_center=(2.75, -0.8),
)


def site_of(handle: Any) -> Site:
    return getattr(handle, "site", VG12_SITE)


def needs(backend: Any, *capabilities: str) -> None:
    """Skip the test unless the driver declares one of ``capabilities``: the contract of
    a capability binds only drivers that claim it."""
    declared = set(backend.info["capabilities"])
    if not declared & set(capabilities):
        pytest.skip(f"the driver declares none of {', '.join(capabilities)}")


class SimBackend:
    """``eva sim`` at twice real time."""

    robot = "eva"
    extra: tuple[str, ...] = ()

    def __init__(self, tmp: Path) -> None:
        self.truth_path = tmp / "sim_truth.json"
        self._process = SimProcess(
            VG12, speed="2", extra=("--truth", str(self.truth_path), *self.extra)
        )
        self.endpoint = self._process.endpoint
        self.process = self._process.process

    def stop(self) -> None:
        self._process.stop()

    def kill(self) -> None:
        self.process.kill()
        self.process.wait(10)
        self._process.stop()


class SimSdkMotionBackend(SimBackend):
    """The simulator with only navigate and dock native: rotate, circle and recovery run
    in the SDK on velocity commands, as on a robot that only takes cmd_vel."""

    extra = ("--sdk-motion",)


DRIVERS: dict[str, Callable[[Path], Any]] = {
    "sim": SimBackend,
    "sim_sdk_motion": SimSdkMotionBackend,
}

try:  # the ROS 1 driver, through eva ros1-sim and eva ros1-bridge on a real rosmaster
    from ros1.ros1_harness import Ros1Backend  # type: ignore[import-not-found]

    DRIVERS["ros1"] = Ros1Backend
except ImportError:  # pragma: no cover - the harness ships with the ROS 1 driver
    pass


def _outside_driver(spec: str) -> Callable[[Path], Any]:
    module, _, attribute = spec.partition(":")
    if not module or not attribute:
        raise pytest.UsageError(f"{DRIVER_ENV}={spec!r}: expected module:attribute")
    try:
        return getattr(importlib.import_module(module), attribute)  # type: ignore[no-any-return]
    except (ImportError, AttributeError) as exc:
        raise pytest.UsageError(f"{DRIVER_ENV}={spec!r}: {exc}") from None


if os.environ.get(DRIVER_ENV):  # an integrator's driver, checked alone
    DRIVERS = {"outside": _outside_driver(os.environ[DRIVER_ENV])}


@pytest.fixture(params=sorted(DRIVERS), scope="module")
def driver_name(request: pytest.FixtureRequest) -> str:
    return str(request.param)


@pytest.fixture(scope="module")
def backend_proc(driver_name: str, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    """One backend per driver for the module's non-destructive tests."""
    handle = DRIVERS[driver_name](tmp_path_factory.mktemp(driver_name))
    yield handle
    handle.stop()


@pytest.fixture
def fresh_backend(driver_name: str, tmp_path: Path) -> Iterator[Any]:
    """A backend of its own, for tests that kill it or leave the robot elsewhere."""
    handle = DRIVERS[driver_name](tmp_path)
    yield handle
    handle.stop()


@pytest.fixture
def client_of() -> Iterator[Callable[[Any], Any]]:
    """A connected ``eva_missions.backend.Backend`` (the executive's view) of a handle."""
    from eva_missions.backend import Backend
    from eva_missions.transport.session import open_session

    opened: list[tuple[Any, Any]] = []

    def connect(handle: Any) -> Any:
        session = open_session(connect=[handle.endpoint])
        backend = Backend(session, handle.robot)
        opened.append((session, backend))
        backend.connect(30.0)
        return backend

    yield connect
    for session, backend in opened:
        try:
            backend.close()
        finally:
            session.close()
