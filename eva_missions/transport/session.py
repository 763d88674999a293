"""Zenoh peer sessions with explicit endpoints: no router, no scouting.

Lessons that shape this module: sessions must be closed deterministically (a session
left open with callback subscribers hangs the interpreter at exit), a process must not
fork after opening one, and a 1 s link lease detects a hung peer in about 1 s.

Across machines (``docs/deployment.md``) a process is given a zenoh settings file
(``--zenoh-config``, ``use_zenoh_config``): TLS, user and password, access control,
merged over these defaults for every session the process opens.
"""

from __future__ import annotations

import ipaddress
import json
import re
import socket
from collections.abc import Sequence
from typing import Any

import zenoh

from eva_missions.transport.config_file import ZenohConfigError, ZenohSettings, load, merge

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
LEASE_MS = 1000


MODES = ("peer", "router", "client")
# With a settings file, a client session that cannot link (refused credentials, nobody
# listening) fails after this long unless the file says otherwise (connect/timeout_ms):
# Eva's default, retrying for ever, would hang a refused tool without a word.
CLIENT_CONNECT_TIMEOUT_MS = 5000
# A backend spawned a moment ago listens a few hundred ms later: zenoh's own first retry
# after 1 s would add most of a second to every embedded run's start-up. Only a session
# to a child it has just spawned asks for it (``fast_retry``); every other link keeps
# zenoh's schedule, under which the suite's loaded runs rode out their link stalls.
CONNECT_RETRY = {"period_init_ms": 20, "period_max_ms": 1000, "period_increase_factor": 1.25}

_settings: ZenohSettings | None = None


def use_zenoh_config(path: str | None) -> ZenohSettings | None:
    """Merge the zenoh settings of ``path`` into every session this process opens from now
    on (None: Eva's defaults alone). Raise ZenohConfigError (one line) for a file that
    cannot be read or that zenoh refuses."""
    global _settings
    if path is None:
        _settings = None
        return None
    settings = load(path)
    try:
        build_config(settings, [], [DEFAULT_ENDPOINT], LEASE_MS, "peer")
    except zenoh.ZError as exc:
        reason = zenoh_error_text(exc, settings)
        raise ZenohConfigError(f"--zenoh-config {path}: {reason}") from None
    _settings = settings
    return settings


def zenoh_settings() -> ZenohSettings | None:
    """The settings file in use (``use_zenoh_config``), or None."""
    return _settings


def session_config(
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    lease_ms: int = LEASE_MS,
    mode: str = "peer",
    fast_retry: bool = False,
) -> zenoh.Config:
    """A configuration with only the given endpoints and a short link lease.

    ``peer`` is the default for backends and executives. An executive that listens for
    operator tools runs as ``router`` so that the tools, as ``client`` sessions on its
    control endpoint, also reach the backend behind it (zenoh peers do not forward).
    With a settings file in use (``use_zenoh_config``) its settings are merged in; see
    ``build_config``.
    """
    if mode not in MODES:
        raise ValueError(f"zenoh mode '{mode}' is not one of {', '.join(MODES)}")
    if _settings is not None:
        return build_config(_settings, listen, connect, lease_ms, mode)
    config: zenoh.Config = zenoh.Config()  # the stubs' Self is Any on Python 3.10
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("scouting/gossip/enabled", "false")
    # With scouting off there is nobody to scout for, yet a router's open waits out the
    # scouting delay (500 ms by default) before it returns: half a second of every
    # `eva run` with its control endpoint. Links come up by connect/endpoints.
    config.insert_json5("scouting/delay", "0")
    config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    config.insert_json5("transport/link/tx/lease", str(lease_ms))
    config.insert_json5("transport/link/tx/keep_alive", "4")
    # No shared-memory transport: Eva's messages are small, and a session must not depend
    # on /dev/shm (a container's is small; a process with a file-size limit cannot map it).
    config.insert_json5("transport/shared_memory/enabled", "false")
    # Keep retrying to connect a little while a freshly spawned backend comes up.
    config.insert_json5("connect/timeout_ms", "-1")
    config.insert_json5("connect/exit_on_failure", "false")
    if fast_retry:
        config.insert_json5("connect/retry", json.dumps(CONNECT_RETRY))
    return config


def eva_defaults(
    listen: Sequence[str], connect: Sequence[str], lease_ms: int, mode: str
) -> dict[str, Any]:
    """What ``session_config`` sets, as zenoh's nested settings."""
    return {
        "mode": mode,
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}, "delay": 0},
        "listen": {"endpoints": list(listen)},
        "connect": {
            "endpoints": list(connect),
            "timeout_ms": -1,
            "exit_on_failure": False,
        },
        "transport": {
            "link": {"tx": {"lease": lease_ms, "keep_alive": 4}},
            "shared_memory": {"enabled": False},
        },
    }


def build_config(
    settings: ZenohSettings,
    listen: Sequence[str],
    connect: Sequence[str],
    lease_ms: int = LEASE_MS,
    mode: str = "peer",
) -> zenoh.Config:
    """Eva's defaults with a settings file's over them.

    The endpoints are always the caller's. The file's ``mode`` replaces ``peer`` in a
    session that only connects (a tool, a robot or an executive that reaches a router:
    zenoh routers relay between clients, not between peers); a session that listens
    keeps its mode, and so does one Eva opens as a router or a client. A client session
    gives up linking after CLIENT_CONNECT_TIMEOUT_MS unless the file sets
    ``connect/timeout_ms``.
    """
    values = merge(eva_defaults(listen, connect, lease_ms, mode), settings.values)
    if mode == "peer" and not listen and settings.mode is not None:
        values["mode"] = settings.mode
    else:
        values["mode"] = mode
    values["listen"]["endpoints"] = list(listen)
    values["connect"]["endpoints"] = list(connect)
    if values["mode"] == "client" and settings.get("connect", "timeout_ms") is None:
        values["connect"]["timeout_ms"] = CLIENT_CONNECT_TIMEOUT_MS
    config: zenoh.Config = zenoh.Config.from_json5(json.dumps(values))
    return config


# A ZError, so that every ``except zenoh.ZError`` still catches it (the stubs mark the
# class final; it is an ordinary exception class).
class LinkRefused(zenoh.ZError):  # type: ignore[misc]
    """A session with a settings file could not link; ``str()`` is one line without
    zenoh's source locations or any secret."""


def open_config(config: zenoh.Config, connect: Sequence[str] = ()) -> zenoh.Session:
    """``zenoh.open``; with a settings file in use, a failure is LinkRefused."""
    try:
        return zenoh.open(config)
    except zenoh.ZError as exc:
        if _settings is None:
            raise
        raise LinkRefused(link_failure(exc, connect)) from None


def open_session(
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    mode: str = "peer",
    fast_retry: bool = False,
) -> zenoh.Session:
    """Open a session; close it with ``session.close()`` or use it as a context manager.
    ``fast_retry``: connecting to a backend this process has just spawned (CONNECT_RETRY)."""
    config = session_config(listen, connect, mode=mode, fast_retry=fast_retry)
    return open_config(config, connect)


def link_failure(exc: BaseException, connect: Sequence[str] = ()) -> str:
    """One line for a session that could not open or link."""
    text = zenoh_error_text(exc, _settings)
    if connect and text.startswith("Unable to connect to any of"):
        where = ", ".join(connect)
        text = (
            f"cannot link to {where}: refused, or nothing listens there (check the "
            "router's address, and the CA certificate, user and password of --zenoh-config)"
        )
    return text


def access_hint() -> str:
    """With a settings file in use, what else an unanswered request may mean."""
    if _settings is None:
        return ""
    user = _settings.get("transport", "auth", "usrpwd", "user")
    who = f"user '{user}'" if isinstance(user, str) else "a session without a user"
    return f"; or the routers' access control does not let {who} send it"


def zenoh_error_text(exc: BaseException, settings: ZenohSettings | None = None) -> str:
    """Zenoh's error text on one line, without its source locations (`` at /x.rs:61``),
    the ``Single(...)`` wrappers or the settings file's secrets."""
    text = re.sub(r"\s+at \S+\.rs:\d+\.?", "", str(exc))
    text = re.sub(r"Single\(([^)]*)\)", r"\1", text)
    text = " ".join(text.split()).rstrip(".!") or type(exc).__name__
    return settings.redact(text) if settings is not None else text


def is_loopback_endpoint(endpoint: str) -> bool:
    """Whether ``proto/host:port`` can only be reached from this machine."""
    host = endpoint.partition("/")[2].rpartition(":")[0].strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_exposed_listeners(listen: Sequence[str], option: str = "--listen") -> None:
    """ValueError (one line, naming ``option``) for a listener other machines can reach
    without TLS and authentication: whatever listens there could move the robot."""
    for endpoint in listen:
        if is_loopback_endpoint(endpoint):
            continue
        if endpoint.partition("/")[0] not in ("tls", "quic"):
            raise ValueError(
                f"{option} {endpoint}: reachable from other machines, so it must be tls/ "
                "(with --zenoh-config: certificates, users and access control; "
                "docs/deployment.md)"
            )
        if _settings is None or not _settings.authenticates:
            raise ValueError(
                f"{option} {endpoint}: reachable from other machines, so it needs "
                "--zenoh-config with a user dictionary (transport/auth/usrpwd/"
                "dictionary_file) or client certificates (enable_mtls); docs/deployment.md"
            )


def free_loopback_endpoint() -> str:
    """A TCP endpoint on a free loopback port, for an embedded backend."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    return f"tcp/127.0.0.1:{port}"


def validate_endpoint(endpoint: str) -> str:
    """Raise ValueError with a one-line message unless ``endpoint`` looks like proto/host:port."""
    proto, sep, address = endpoint.partition("/")
    host, colon, port = address.rpartition(":")
    if not sep or proto not in ("tcp", "udp", "tls", "quic", "ws") or not colon or not host:
        raise ValueError(f"endpoint '{endpoint}' must look like tcp/127.0.0.1:7447")
    if not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"endpoint '{endpoint}' has an invalid port")
    return endpoint
