"""Zenoh transport: session configuration, request/response with timeouts, actions,
streams and liveliness. Both the executive and backends use it."""

from eva_missions.transport.errors import BackendLost, BackendMissing, CallTimeout, TransportError
from eva_missions.transport.session import DEFAULT_ENDPOINT, open_session, session_config

__all__ = [
    "BackendLost",
    "BackendMissing",
    "CallTimeout",
    "DEFAULT_ENDPOINT",
    "TransportError",
    "open_session",
    "session_config",
]
