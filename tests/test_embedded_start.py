"""An embedded simulator that dies while it starts is reported at once, not after the
connect timeout (30 s): real child process, real zenoh session."""

from __future__ import annotations

import argparse
import time
from contextlib import ExitStack
from pathlib import Path

import pytest

from eva_missions.backend import Backend
from eva_missions.embedded_sim import EmbeddedSimulator
from eva_missions.runner import EMBEDDED_CONNECT_TIMEOUT_S, InputError, connect_backend
from eva_missions.transport.errors import BackendLost
from eva_missions.transport.session import free_loopback_endpoint, open_session


def test_a_simulator_that_dies_starting_is_said_with_its_own_error_at_once(
    tmp_path: Path,
) -> None:
    # the world is checked before the child starts in eva run; here it is not, so the
    # child itself fails to start, as it would for any reason found only there
    sim = EmbeddedSimulator(str(tmp_path / "no-world.yaml"), "eva", None, 0, tmp_path / "t.json")
    args = argparse.Namespace(connect=None, control=None, robot="eva", reconnect_s=0.0)
    started = time.monotonic()
    with ExitStack() as stack:
        stack.callback(sim.stop)
        with pytest.raises(InputError, match="cannot read world file"):
            connect_backend(args, tmp_path, stack, "run", sim)
    assert time.monotonic() - started < EMBEDDED_CONNECT_TIMEOUT_S / 3


def test_connect_ends_when_the_backend_is_gone_and_waits_while_it_may_come() -> None:
    with open_session(connect=[free_loopback_endpoint()]) as session:
        backend = Backend(session, "eva")
        try:
            started = time.monotonic()
            with pytest.raises(BackendLost, match="exited"):
                backend.connect(20.0, gone=lambda: time.monotonic() - started > 0.3)
            assert 0.3 <= time.monotonic() - started < 2.0
            started = time.monotonic()
            with pytest.raises(BackendLost, match="appeared within 0.5 s"):
                backend.connect(0.5, gone=lambda: False)
            assert time.monotonic() - started >= 0.5
        finally:
            backend.close()
