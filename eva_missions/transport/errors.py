"""Transport failures, each a distinct type so callers can tell them apart."""


class TransportError(RuntimeError):
    """Base class: something went wrong talking to a peer."""


class BackendMissing(TransportError):
    """Nobody serves the key: no backend is running or reachable."""


class CallTimeout(TransportError):
    """A backend serves the key but did not answer within the timeout."""


class BackendLost(TransportError):
    """The backend's liveliness token disappeared (it died or hung)."""


class RemoteError(TransportError):
    """The backend answered with an error reply."""
