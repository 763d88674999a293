"""The console's web server: Starlette on uvicorn, one page, a JSON API and a WebSocket.

Routes (``ROBOT`` is a robot name):

* ``GET /``: the page; ``/static/...``: its script and style (shipped with the package).
* ``GET /api/robots``: the robots heard of; ``GET /api/robots/ROBOT/world``: the world
  description with the map's metadata; ``GET /api/robots/ROBOT/map.png``: the map.
* ``GET /api/robots/ROBOT/camera/rgb.jpg`` (or ``ir.jpg``): one camera frame as JPEG,
  its metadata in the ``X-Eva-Frame`` header. The page asks for the next frame when the
  last one has arrived, so a slow link lowers the frame rate instead of queueing frames.
* ``POST /api/robots/ROBOT/command/NAME``: a mission command (``pause``, ``resume``,
  ``cancel``, ``status``, ``answer {text, qid?}``, ``goto {x, y, replace?}``,
  ``goto_cancel``, ``capture``).
* ``WS /ws?robot=ROBOT``: live updates to the page (JSON messages with a ``type``) and
  teleop from it (``takeover {active}``, ``cmd {linear, angular}``, ``select {robot}``).

Security (``Guard``): the server binds loopback unless told otherwise. On any other
address a token is required (``--token``, or one generated and printed once), for every
API call and the WebSocket: ``Authorization: Bearer T``, ``X-Eva-Token: T`` or
``?token=T``. A request whose ``Origin`` is not the page's own is refused, and so is a
POST that is not JSON (no cross-site form can post one). On loopback the ``Host``
header must name loopback too, which defeats DNS rebinding. ``--cert``/``--key`` serve
HTTPS (uvicorn's TLS).
"""

from __future__ import annotations

import asyncio
import contextlib
import ipaddress
import json
import math
import secrets
import socket
import sys
import time
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlencode

import uvicorn
import zenoh
from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Mount, Route, WebSocketRoute
from starlette.staticfiles import StaticFiles
from starlette.types import ASGIApp, Receive, Scope, Send
from starlette.websockets import WebSocket, WebSocketClose, WebSocketDisconnect

from eva_missions.console.http_guard import GuardedH11Protocol, raise_open_file_limit
from eva_missions.console.hub import ConsoleError, Hub, RobotView
from eva_missions.protocol import ProtocolError, check_robot_name

STATIC = Path(__file__).resolve().parent / "static"
DEFAULT_HTTP = "127.0.0.1:8765"
COMMANDS = ("pause", "resume", "cancel", "status", "answer", "goto", "goto_cancel", "capture")
CAMERAS = ("rgb", "ir")
MIN_TOKEN_CHARS = 16
WAIT_RETRY_S = 0.25
MAX_BODY_BYTES = 64 * 1024  # a command is a few numbers or a line of text
LOOPBACK_NAMES = ("localhost",)


class BadArgument(ValueError):
    """A command-line argument the console cannot use; the message is one line."""


@dataclass(frozen=True)
class Settings:
    host: str
    port: int
    token: str | None
    cert: Path | None
    key: Path | None

    @property
    def loopback(self) -> bool:
        return is_loopback(self.host)

    @property
    def scheme(self) -> str:
        return "https" if self.cert else "http"


def is_loopback(host: str) -> bool:
    host = host.strip("[]")
    if host.lower() in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name: it may resolve to anything


def parse_http(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (``[::1]:8765`` for IPv6); port 0 picks a free one."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) < 65536:
        raise BadArgument(f"--http '{text}': expected HOST:PORT, e.g. {DEFAULT_HTTP}")
    return host.strip("[]"), int(port)


def make_settings(http: str, token: str | None, cert: str | None, key: str | None) -> Settings:
    host, port = parse_http(http)
    if token is not None and len(token) < MIN_TOKEN_CHARS:
        raise BadArgument(f"--token must be at least {MIN_TOKEN_CHARS} characters")
    if token is not None and not (token.isascii() and token.isprintable() and " " not in token):
        # it travels in a header and a URL: printable ASCII only, as HTTP headers are
        raise BadArgument("--token must be printable ASCII without spaces")
    if (cert is None) != (key is None):
        raise BadArgument("--cert and --key go together")
    for name, path in (("--cert", cert), ("--key", key)):
        if path is not None and not Path(path).is_file():
            raise BadArgument(f"{name} '{path}': no such file")
    if cert is not None and key is not None:
        _check_tls_pair(cert, key)
    if token is None and not is_loopback(host):
        token = secrets.token_urlsafe(24)  # printed once, with the address
    return Settings(host, port, token, Path(cert) if cert else None, Path(key) if key else None)


def _check_tls_pair(cert: str, key: str) -> None:
    """Load the pair as the server will, before anything is printed or bound: a file that
    is no PEM, or a key of another certificate, is a one-line error."""
    import ssl

    try:
        ssl.create_default_context(ssl.Purpose.CLIENT_AUTH).load_cert_chain(cert, key)
    except (ssl.SSLError, OSError, ValueError) as exc:
        reason = getattr(exc, "reason", None) or str(exc) or type(exc).__name__
        raise BadArgument(
            f"--cert '{cert}' --key '{key}': not a PEM certificate and its private key ({reason})"
        ) from None


# -- security ---------------------------------------------------------------------------------
class Guard:
    """ASGI middleware: Host, Origin, JSON-only POSTs and the token (see the module doc)."""

    def __init__(self, app: ASGIApp, settings: Settings) -> None:
        self.app = app
        self.settings = settings

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        problem = self.problem(scope)
        if problem is None:
            await self.app(scope, receive, send)
        elif scope["type"] == "websocket":
            await WebSocketClose(code=1008, reason=problem[1])(scope, receive, send)
        else:
            await _JSON({"error": problem[1]}, status_code=problem[0])(scope, receive, send)

    def problem(self, scope: Scope) -> tuple[int, str] | None:
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        host = headers.get("host", "")
        if self.settings.loopback and not is_loopback(_host_name(host)):
            return 403, f"host '{host}' is not loopback"
        origin = headers.get("origin")
        scheme = {"ws": "http", "wss": "https"}.get(scope.get("scheme", ""), scope.get("scheme"))
        if origin is not None and origin != f"{scheme}://{host}":
            return 403, f"cross-origin request from '{origin}' refused"
        path = scope.get("path", "")
        if scope["type"] == "http" and scope.get("method") == "POST":
            if not headers.get("content-type", "").startswith("application/json"):
                return 415, "commands are JSON (Content-Type: application/json)"
        guarded = path.startswith("/api/") or path == "/ws"
        if guarded and self.settings.token is not None:
            given = _token_of(scope, headers).encode("utf-8", "surrogateescape")
            if not secrets.compare_digest(given, self.settings.token.encode()):
                return 401, "a valid token is required"
        return None


def _host_name(host_header: str) -> str:
    if host_header.startswith("["):
        return host_header[1:].split("]")[0]
    return host_header.rsplit(":", 1)[0] if host_header.count(":") == 1 else host_header


def _token_of(scope: Scope, headers: dict[str, str]) -> str:
    auth = headers.get("authorization", "")
    if auth.lower().startswith("bearer "):
        return auth[7:].strip()
    if "x-eva-token" in headers:
        return headers["x-eva-token"].strip()
    query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
    tokens: list[str] = query.get("token") or [""]
    return tokens[0]


# -- the application --------------------------------------------------------------------------
async def _with_world(hub: Hub, robot: str) -> RobotView:
    """The robot's view, its world fetched first if it is alive and has none yet (a page
    or tool may ask the moment the backend appears, before the hub's own fetch is back);
    waits at most WORLD_WAIT_S."""
    view = hub.peek(robot)
    if view.world is not None or not view.backend_alive or robot not in hub.robots:
        return view
    deadline = time.monotonic() + WORLD_WAIT_S
    if not view.world_pending:
        with contextlib.suppress(asyncio.TimeoutError):
            await asyncio.wait_for(hub.load_world(robot), WORLD_WAIT_S)
    while view.world is None and view.world_pending and time.monotonic() < deadline:
        await asyncio.sleep(0.05)
    return view


WORLD_WAIT_S = 5.0


def _error(status: int, message: str) -> JSONResponse:
    return _JSON({"error": message}, status_code=status)


def _robot(request: Request | WebSocket) -> str:
    robot = request.path_params.get("robot") or request.query_params.get("robot") or ""
    try:
        return check_robot_name(robot)
    except ProtocolError as exc:
        raise BadArgument(str(exc)) from None


def build_app(session: zenoh.Session, settings: Settings) -> ASGIApp:
    """The Starlette application over an open zenoh ``session``, behind the Guard."""
    state: dict[str, Hub] = {}

    @contextlib.asynccontextmanager
    async def lifespan(app: Starlette) -> AsyncIterator[None]:
        hub = state["hub"] = Hub(session, asyncio.get_running_loop())
        hub.start()
        housekeeping = asyncio.create_task(hub.run_housekeeping())
        try:
            yield
        finally:
            housekeeping.cancel()
            for view in hub.robots.values():
                if view.teleop_owner is not None:
                    hub.release_teleop(view)
            hub.close()

    async def index(request: Request) -> Response:
        return FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-cache"})

    async def robots(request: Request) -> Response:
        hub = state["hub"]
        return _JSON({"robots": hub.robot_list(), "default": hub.default_robot()})

    async def world(request: Request) -> Response:
        view = await _with_world(state["hub"], _robot(request))
        if view.world is None:
            return _error(404, f"no world description from robot '{view.robot}' yet")
        return _JSON(view.world)

    async def map_png(request: Request) -> Response:
        view = await _with_world(state["hub"], _robot(request))
        if view.map_png is None:
            return _error(404, f"no map from robot '{view.robot}' yet")
        return Response(view.map_png, media_type="image/png")

    async def camera(request: Request) -> Response:
        kind = request.path_params["kind"]
        if kind not in CAMERAS:
            return _error(404, f"no camera '{kind}' (rgb or ir)")
        try:
            jpeg, meta = await state["hub"].camera(_robot(request), kind)
        except ConsoleError as exc:
            return _error(502, str(exc))
        headers = {"X-Eva-Frame": json.dumps(meta), "Cache-Control": "no-store"}
        return Response(jpeg, media_type="image/jpeg", headers=headers)

    async def command(request: Request) -> Response:
        name = request.path_params["name"]
        if name not in COMMANDS:
            return _error(404, f"no command '{name}' (one of {', '.join(COMMANDS)})")
        raw = await _bounded_body(request)
        if raw is None:
            return _error(413, f"a command is at most {MAX_BODY_BYTES} bytes")
        try:
            body = json.loads(raw) if raw else {}
        except (ValueError, RecursionError):  # not JSON, not UTF-8, nested too deep
            body = None
        if not isinstance(body, dict):
            return _error(400, "the body must be a JSON object")
        hub, robot = state["hub"], _robot(request)
        try:
            if name == "goto":
                x, y = _finite(body.get("x"), "x"), _finite(body.get("y"), "y")
                replace = body.get("replace", False)
                if not isinstance(replace, bool):
                    raise BadArgument("goto: replace must be true or false")
                return _JSON(await hub.goto(robot, x, y, replace))
            request_body = _command_body(name, body)
            return _JSON(await hub.command(robot, name, request_body))
        except ConsoleError as exc:
            return _error(exc.status, str(exc))

    async def live(websocket: WebSocket) -> None:
        hub = state["hub"]
        robot = websocket.query_params.get("robot") or hub.default_robot()
        try:
            check_robot_name(robot)
        except ProtocolError as exc:
            await websocket.close(code=1008, reason=str(exc))
            return
        await websocket.accept()
        client = hub.attach(robot)
        pump = asyncio.create_task(_pump(websocket, client))
        try:
            while True:
                message = await websocket.receive()
                if message["type"] == "websocket.disconnect":
                    break
                if message.get("text") is not None:  # binary frames are not ours: ignored
                    _page_message(hub, client, message["text"])
        except WebSocketDisconnect:
            pass
        finally:
            hub.detach(client)
            pump.cancel()

    app = Starlette(
        routes=[
            Route("/", index),
            Route("/api/robots", robots),
            Route("/api/robots/{robot}/world", world),
            Route("/api/robots/{robot}/map.png", map_png),
            Route("/api/robots/{robot}/camera/{kind}.jpg", camera),
            Route("/api/robots/{robot}/command/{name}", command, methods=["POST"]),
            WebSocketRoute("/ws", live),
            Mount("/static", StaticFiles(directory=STATIC), name="static"),
        ],
        lifespan=lifespan,
        exception_handlers={BadArgument: lambda request, exc: _error(400, str(exc))},
    )
    return Guard(app, settings)


async def _bounded_body(request: Request) -> bytes | None:
    """The request body, or None once it grows past MAX_BODY_BYTES (read no further)."""
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > MAX_BODY_BYTES:
            return None
        chunks.append(chunk)
    return b"".join(chunks)


def _finite(value: Any, name: str) -> float:
    # a JSON number only: float() would take true as 1 and "1e3" as 1000
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise BadArgument(f"goto: {name} must be a number")
    number = float(value)
    if not math.isfinite(number):
        raise BadArgument(f"goto: {name} must be finite")
    return number


def _command_body(name: str, body: dict[str, Any]) -> dict[str, Any]:
    if name != "answer":
        return {}
    text = body.get("text")
    if not isinstance(text, str) or not text.strip():
        raise BadArgument("answer: text must be a non-empty string")
    qid = body.get("qid")
    if qid is not None and not isinstance(qid, str):
        raise BadArgument("answer: qid must be a string (the question's id)")
    return {"text": text.strip(), **({"qid": qid} if qid is not None else {})}


def _page_message(hub: Hub, client: Any, text: str) -> None:
    try:
        message = json.loads(text)
    except (ValueError, RecursionError):
        return  # a page of ours never sends this; ignore rather than drop the link
    if not isinstance(message, dict):
        return
    kind = message.get("type")
    if kind in ("takeover", "cmd"):
        hub.teleop(client, message)
    elif kind == "select":
        try:
            robot = check_robot_name(str(message.get("robot", "")))
        except ProtocolError:
            return
        hub.detach(client)
        client.robot = robot
        hub.clients[client.cid] = client
        hub.welcome(client)


async def _pump(websocket: WebSocket, client: Any) -> None:
    """Send the page its messages in order; a page that falls far behind is closed."""
    with contextlib.suppress(Exception):
        while True:
            message = await client.queue.get()
            if client.overflowed:
                await websocket.close(code=1013, reason="too slow")
                return
            await websocket.send_text(to_json(message))


def to_json(message: Any) -> str:
    """JSON the browser can parse: NaN and infinities (a skill's feedback may hold them)
    become null, as ``JSON.parse`` accepts neither."""
    try:
        return json.dumps(message, separators=(",", ":"), allow_nan=False)
    except ValueError:
        return json.dumps(_finite_only(message), separators=(",", ":"), allow_nan=False)


def _finite_only(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite_only(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_only(v) for v in value]
    return value


class _JSON(JSONResponse):
    def render(self, content: Any) -> bytes:
        return to_json(content).encode()


# -- the command ------------------------------------------------------------------------------
def _bind(settings: Settings) -> socket.socket:
    family = socket.AF_INET6 if ":" in settings.host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((settings.host, settings.port))
    except OSError as exc:
        sock.close()
        raise BadArgument(f"--http {settings.host}:{settings.port}: {exc.strerror}") from None
    sock.set_inheritable(True)
    return sock  # bound (a port in use is found now), listening once there is a console


def open_console_session(connect: list[str], waiting: Callable[[], bool]) -> Any:
    """One endpoint: a zenoh client of it (an executive's router then routes to the backend
    behind it). Several: a peer linked to each, so robots on separate endpoints are seen."""
    from eva_missions.monitor import _FAST_RETRY, open_client_session
    from eva_missions.transport.session import session_config

    if len(connect) == 1:
        return open_client_session(connect[0], waiting)
    config = session_config(connect=connect, mode="peer")
    config.insert_json5("connect/retry", _FAST_RETRY)
    return zenoh.open(config)


def _wait_for_listener(endpoint: str, waiting: Callable[[], bool]) -> None:
    """Until a TCP endpoint accepts connections (a zenoh client session blocks, silently,
    in native code until then; here the operator is told, and Ctrl-C works)."""
    proto, _, address = endpoint.partition("/")
    if proto != "tcp":
        return
    host, _, port = address.rpartition(":")
    while True:
        try:
            with socket.create_connection((host.strip("[]"), int(port)), timeout=1.0):
                return
        except OSError:
            waiting()
            time.sleep(WAIT_RETRY_S)


def console_command(
    connect: list[str],
    robot: str,
    http: str,
    token: str | None,
    cert: str | None,
    key: str | None,
) -> int:
    """Serve the console until Ctrl-C or SIGTERM. Exit status 0, 2 for a bad argument."""
    from eva_missions.transport.session import validate_endpoint

    try:
        for endpoint in connect:
            validate_endpoint(endpoint)
        check_robot_name(robot)
        settings = make_settings(http, token, cert, key)
        sock = _bind(settings)
    except (ValueError, ProtocolError) as exc:
        print(f"eva console: {exc}", file=sys.stderr)
        return 2
    told: list[bool] = []

    def waiting() -> bool:
        if not told:
            told.append(True)
            shown = ", ".join(connect)
            print(f"eva console: waiting for {shown} (Ctrl-C to quit)", file=sys.stderr, flush=True)
        return False

    try:
        if len(connect) == 1:
            _wait_for_listener(connect[0], waiting)
        session = open_console_session(connect, waiting)
    except KeyboardInterrupt:
        sock.close()
        return 130
    assert session is not None
    with session, sock:
        # Only now: while the console waits, a browser is refused at once instead of
        # being accepted and left without an answer.
        try:
            sock.listen(128)
        except OSError as exc:  # another console bound the port while both waited
            print(f"eva console: --http {http}: {exc.strerror}", file=sys.stderr)
            return 2
        _announce(settings, sock, robot)
        raise_open_file_limit()
        config = uvicorn.Config(
            build_app(session, settings),
            http=GuardedH11Protocol,  # a deadline on request headers (slowloris)
            log_level="warning",
            ws="websockets-sansio",
            lifespan="on",
            ssl_certfile=str(settings.cert) if settings.cert else None,
            ssl_keyfile=str(settings.key) if settings.key else None,
            timeout_graceful_shutdown=2,
        )
        uvicorn.Server(config).run(sockets=[sock])
    return 0


def _announce(settings: Settings, sock: socket.socket, robot: str) -> None:
    host, port = sock.getsockname()[:2]
    shown = f"[{host}]" if ":" in host else host
    fields = {"robot": robot, **({"token": settings.token} if settings.token else {})}
    query = "?" + urlencode(fields)  # a token with '&', '#' or '+' must reach the page whole
    print(f"eva console: {settings.scheme}://{shown}:{port}/{query}", flush=True)
    if not settings.loopback and settings.cert is None:
        print(
            "eva console: warning: serving a non-loopback address without TLS "
            "(--cert/--key); the token travels in clear",
            file=sys.stderr,
            flush=True,
        )
