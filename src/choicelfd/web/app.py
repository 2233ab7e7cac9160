"""The teaching console's web server: a small FastAPI app over a console.

The server is the single source of truth; the page only draws what it is sent and posts the
teacher's keys. It listens on 127.0.0.1 only. Its routes, their JSON bodies and the one error
shape (``{"error": {"status", "code", "message", "field"}}``) are documented in
``docs/console-api.md``; a test checks that page against the routes of :func:`create_app`.

Every error, whatever its cause, is answered in that shape and changes nothing; a demonstration
or correction is committed to the session file before the reply is sent.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import signal
import socket
import sqlite3
import sys
import threading
import webbrowser
from collections.abc import Callable, Iterator, Mapping
from importlib import resources
from pathlib import Path
from typing import Any

try:
    from fastapi import FastAPI, Request
    from fastapi.concurrency import run_in_threadpool
    from fastapi.responses import FileResponse, JSONResponse, PlainTextResponse, Response
    from fastapi.staticfiles import StaticFiles
    from starlette.exceptions import HTTPException
    from starlette.types import Message, Receive, Scope, Send

    from choicelfd.web._http import ConsoleH11Protocol, clip, error_body
except ImportError as exc:  # pragma: no cover - only without the extra
    raise ImportError(
        "the teaching console needs the web extra: pip install 'choicelfd[web]'"
    ) from exc

from choicelfd.tasks.base import Task
from choicelfd.web._views import view_for
from choicelfd.web.console import BadInput, ConsoleError, TeachingConsole
from choicelfd.web.launch import console_for, open_store

__all__ = ["HOST", "MAX_BODY_BYTES", "create_app", "serve", "server_config"]

logger = logging.getLogger(__name__)

#: The only address the console listens on: it is a local tool, not a public service.
HOST = "127.0.0.1"
#: The largest request body accepted, in bytes (a message of the console is under 100 bytes).
MAX_BODY_BYTES = 16 * 1024
#: The host names the console answers to (a guard against DNS rebinding).
ALLOWED_HOSTS = (HOST, "localhost")

_CODES = {400: "bad_request", 404: "not_found", 405: "method_not_allowed", 413: "body_too_large"}


def _static_dir() -> Path:
    return Path(str(resources.files("choicelfd.web").joinpath("static")))


def _error_response(
    status: int,
    code: str,
    message: str,
    field: str | None = None,
    headers: Mapping[str, str] | None = None,
) -> JSONResponse:
    """The console's one error reply (:func:`~choicelfd.web._http.error_body`) as a response."""
    return JSONResponse(
        error_body(status, code, message, field), status_code=status, headers=headers
    )


class _BodyTooLarge(BadInput):
    """A request body over :data:`MAX_BODY_BYTES` (HTTP 413)."""

    status = 413

    def __init__(self, what: str) -> None:
        super().__init__(
            "body_too_large",
            f"the request body is too large ({what}); the console accepts at most "
            f"{MAX_BODY_BYTES} bytes",
        )


def _header(scope: Scope, name: bytes) -> str | None:
    for key, value in scope.get("headers", ()):
        if key == name:
            return bytes(value).decode("latin-1")
    return None


def _split_host(value: str) -> tuple[str, int | None] | None:
    """``(host, port)`` of a ``Host`` header value (RFC 9110: ``host [":" port]``), or ``None``.

    An IPv6 address is bracketed (``[::1]:8000``); a port is 1 to 5 digits, at most 65535.
    """
    if value.startswith("["):
        end = value.find("]")
        if end < 0:
            return None
        host, rest = value[: end + 1], value[end + 1 :]
        if rest and not rest.startswith(":"):
            return None
        port = rest[1:] if rest else None
    else:
        host, sep, port_text = value.partition(":")
        port = port_text if sep else None
    if not host or any(c.isspace() or c in "/?#@" for c in host):
        return None
    if port is None:
        return host.lower(), None
    if not (port.isascii() and port.isdigit() and 1 <= len(port) <= 5 and int(port) <= 65535):
        return None
    return host.lower(), int(port)


def _bad_host(value: str | None) -> JSONResponse:
    got = "no Host header" if value is None else f"Host {clip(value)!r}"
    return _error_response(
        400,
        "bad_host",
        f"the console answers only to http://{HOST} or http://localhost (with the server's "
        f"port); got {got}",
        "host",
    )


def _check_origin(origin: str, host: tuple[str, int | None]) -> JSONResponse | None:
    """Refuse a POST whose ``Origin`` is not the page's own (the server's scheme, host, port)."""
    if origin.startswith("http://"):
        other = _split_host(origin[len("http://") :])
        if other is not None and (other[0], other[1] or 80) == (host[0], host[1] or 80):
            return None
    return _error_response(
        403,
        "bad_origin",
        f"the console takes changes only from its own page (Origin http://{host[0]}"
        f"{'' if host[1] is None else f':{host[1]}'} or none); got Origin {clip(origin)!r}",
        "origin",
    )


def _screen(scope: Scope) -> JSONResponse | None:
    """Refuse a request from its head alone: a foreign ``Host``, a POST from another page's
    ``Origin``, a too-large ``Content-Length``."""
    value = _header(scope, b"host")
    host = None if value is None else _split_host(value)
    if host is None or host[0] not in ALLOWED_HOSTS:
        return _bad_host(value)
    origin = _header(scope, b"origin")
    if origin is not None and scope.get("method") not in ("GET", "HEAD"):
        refusal = _check_origin(origin, host)
        if refusal is not None:
            return refusal
    length = _header(scope, b"content-length")
    if length is not None:
        digits = length.strip()
        if not (digits.isascii() and digits.isdigit()):
            return _error_response(
                400,
                "bad_request",
                f"Content-Length must be a number of bytes; got {clip(length)!r}",
            )
        if len(digits) > 18 or int(digits) > MAX_BODY_BYTES:
            exc = _BodyTooLarge(f"Content-Length {clip(digits)}")
            return _error_response(
                exc.status, exc.code, exc.message, headers={"Connection": "close"}
            )
    return None


class _ConsoleApp(FastAPI):
    """FastAPI with an outer guard: the host check, the body limit, and JSON for every error."""

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await super().__call__(scope, receive, send)
            return
        refusal = _screen(scope)
        if refusal is not None:
            await refusal(scope, receive, send)
            return
        received = 0
        started = False

        async def limited_receive() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > MAX_BODY_BYTES:
                    raise _BodyTooLarge(f"more than {MAX_BODY_BYTES} bytes streamed")
            return message

        async def tracking_send(message: Message) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await super().__call__(scope, limited_receive, tracking_send)
        except Exception:  # already answered (as JSON) by the 500 handler when it could be
            logger.exception("error serving %s %s", scope.get("method"), scope.get("path"))
            if not started:
                await _internal_error()(scope, receive, send)


def _internal_error() -> JSONResponse:
    return _error_response(
        500,
        "internal_error",
        "the console failed on this request (a bug; the server's log has the details)",
    )


Console = TeachingConsole


class ConsoleStarting(ConsoleError):
    """The console is not there (HTTP 503): it is still starting, or it failed to start."""

    status = 503


class _Starting:
    """A console built in a thread while the server already serves the page.

    A request that needs the console waits for it; if building it failed, the request is
    answered 503 ``console_failed`` and the server is told to stop (:meth:`start`).
    """

    def __init__(self, page: str, build: Callable[[], Console]) -> None:
        self.page = page
        self._build = build
        self._done = threading.Event()
        self._console: Console | None = None
        self.error: BaseException | None = None

    @classmethod
    def ready(cls, console: Console) -> _Starting:
        """An already built console."""
        out = cls(_page_of(console), lambda: console)
        out._console = console
        out._done.set()
        return out

    def start(self, on_failure: Callable[[], None]) -> None:
        """Build the console in a thread; on failure log it and call ``on_failure``."""

        def run() -> None:
            try:
                self._console = self._build()
            except BaseException as exc:
                self.error = exc
                logger.error("the console could not start: %s", exc)
                on_failure()
            finally:
                self._done.set()

        threading.Thread(target=run, name="choicelfd-console", daemon=True).start()

    def wait(self) -> Console | None:
        """The console once built (``None`` if building it failed)."""
        self._done.wait()
        return self._console

    async def get(self) -> Console:
        """The console, waiting for it while it starts; raise if it failed to start."""
        console = self._console if self._done.is_set() else await run_in_threadpool(self.wait)
        if console is None:
            raise ConsoleStarting(
                "console_failed",
                f"the console could not start ({self.error}); see the server's log",
            )
        return console


def _page_of(console: Console) -> str:
    return console.view.page


def create_app(console: TeachingConsole | _Starting) -> FastAPI:
    """The FastAPI application serving ``console`` (of the obstacle domain, or any task).

    ``console`` may also be one still starting (see :func:`serve`): the page and its files are
    served at once, and a request of the API waits until the console is there.
    """
    app = _ConsoleApp(
        title="choicelfd teaching console", docs_url=None, redoc_url=None, openapi_url=None
    )
    static = _static_dir()
    app.mount("/static", StaticFiles(directory=static), name="static")
    _add_error_handlers(app)
    starting = console if isinstance(console, _Starting) else _Starting.ready(console)
    get, page = starting.get, starting.page

    @app.get("/", include_in_schema=False)
    async def index() -> FileResponse:
        return FileResponse(static / page, headers={"Cache-Control": "no-store"})

    async def run(method: str, *args: Any) -> Any:
        return await run_in_threadpool(getattr(await get(), method), *args)

    async def export() -> PlainTextResponse:
        return await _export(await get())

    async def frame() -> Response:
        png = await run("frame_png")
        return Response(png, media_type="image/png", headers={"Cache-Control": "no-store"})

    app.add_api_route("/api/state", _read(run, "state"), methods=["GET"])
    app.add_api_route("/api/records", _read(run, "records"), methods=["GET"])
    app.add_api_route("/api/export", export, methods=["GET"])
    if page == "index.html":
        app.add_api_route("/api/map", _read(run, "policy_map"), methods=["GET"])
    else:
        app.add_api_route("/api/frame", frame, methods=["GET"])
    for path, (fields, method) in _TURNS.items():
        app.add_api_route(path, _turn(run, fields, method), methods=["POST"])
    return app


#: The POST routes: the fields of their JSON body, and the console's method they call with them.
_TURNS: dict[str, tuple[tuple[str, ...], str]] = {
    "/api/reset": ((), "reset"),
    "/api/step": ((), "step"),
    "/api/demonstrate": (("action", "request"), "demonstrate"),
    "/api/correct": (("action", "step"), "correct"),
    "/api/options": (("enabled",), "set_options"),
}


def _turn(
    run: Callable[..., Any], fields: tuple[str, ...], method: str
) -> Callable[[Request], Any]:
    async def endpoint(request: Request) -> Any:
        data = await _body(request, fields)
        return await run(method, *(data[f] for f in fields))

    return endpoint


def _read(run: Callable[..., Any], method: str) -> Callable[[], Any]:
    async def endpoint() -> Any:
        return await run(method)

    return endpoint


async def _export(console: TeachingConsole) -> PlainTextResponse:
    def dump() -> str:
        try:
            return console.library().dumps()
        except ValueError as exc:  # no oracle: no valid actions to export
            raise BadInput("cannot_export", str(exc), status=409) from None

    text = await run_in_threadpool(dump)
    name = console.store.path.with_suffix(".jsonl").name
    return PlainTextResponse(
        text,
        media_type="application/x-ndjson",
        headers={"Content-Disposition": f'attachment; filename="{name}"'},
    )


def _add_error_handlers(app: FastAPI) -> None:
    """Answer every error in the one JSON shape."""

    @app.exception_handler(ConsoleError)
    async def _refused(request: Request, exc: ConsoleError) -> JSONResponse:
        logger.info("refused %s %s: %s", request.method, request.url.path, clip(exc.message))
        headers = {"Connection": "close"} if isinstance(exc, _BodyTooLarge) else None
        return _error_response(exc.status, exc.code, exc.message, exc.field, headers)

    @app.exception_handler(HTTPException)
    async def _http_error(request: Request, exc: HTTPException) -> JSONResponse:
        status = exc.status_code
        if status == 404:
            message = f"there is no {request.url.path!r} here; the API is under /api/"
        elif status == 405:
            allowed = (exc.headers or {}).get("Allow") or (exc.headers or {}).get("allow")
            message = f"{request.method} is not allowed on {request.url.path!r}" + (
                f"; use {allowed}" if allowed else ""
            )
        else:
            message = str(exc.detail)
        return _error_response(
            status, _CODES.get(status, f"http_{status}"), message, headers=exc.headers
        )

    async def _storage_failed(request: Request, exc: Exception) -> JSONResponse:
        logger.error("storage failed on %s %s: %s", request.method, request.url.path, exc)
        return _error_response(
            503,
            "storage_failed",
            f"the session file could not be written ({exc}); this request was not stored, "
            "and everything stored before is kept: free disk space (or fix the file) and retry",
        )

    app.add_exception_handler(sqlite3.Error, _storage_failed)
    app.add_exception_handler(OSError, _storage_failed)

    @app.exception_handler(Exception)
    async def _bug(request: Request, exc: Exception) -> JSONResponse:
        return _internal_error()


async def _body(request: Request, fields: tuple[str, ...]) -> dict[str, Any]:
    """The JSON object of a POST, with only ``fields``; raises a ConsoleError otherwise."""
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if ctype != "application/json":
        raise BadInput(
            "unsupported_media_type",
            f"send the message as JSON with Content-Type: application/json; got "
            f"{ctype or 'no content type'!r}",
            status=415,
        )
    data = _parse_json(await request.body())
    unknown = sorted(set(data) - set(fields))
    if unknown:
        expected = ", ".join(repr(f) for f in fields) or "no fields"
        raise BadInput(
            "unknown_field",
            f"unexpected field {unknown[0]!r} in the message; expected {expected}",
            unknown[0],
            status=400,
        )
    for f in fields:
        if f not in data:
            raise BadInput("missing_field", f"the message needs the field {f!r}", f)
    return data


def _parse_json(raw: bytes) -> dict[str, Any]:
    try:
        data = json.loads(raw.decode("utf-8"), parse_constant=_no_constant) if raw.strip() else {}
    except (UnicodeDecodeError, ValueError) as exc:  # JSONDecodeError is a ValueError
        raise BadInput("malformed", f"the message is not valid JSON: {exc}", status=400) from None
    except RecursionError:
        raise BadInput(
            "malformed", "the message is nested too deeply to read", status=400
        ) from None
    if not isinstance(data, dict):
        raise BadInput(
            "malformed", f"the message must be a JSON object; got {type(data).__name__}", status=400
        )
    return data


def server_config(app: FastAPI) -> Any:
    """uvicorn's configuration of the console's server (``uvicorn.Config``).

    Its HTTP protocol is :class:`~choicelfd.web._http.ConsoleH11Protocol`, so that even a request
    uvicorn cannot parse is answered in the console's JSON error shape.
    """
    import uvicorn

    return uvicorn.Config(
        app, http=ConsoleH11Protocol, log_level="warning", access_log=False, lifespan="off"
    )


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON value")


def _check_port(port: int) -> None:
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise ValueError(f"port must be an integer in 0-65535 (0: any free port); got {port!r}")


def _bind(port: int) -> socket.socket:
    _check_port(port)
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((HOST, port))
    except OSError as exc:
        sock.close()
        raise ValueError(
            f"cannot listen on {HOST}:{port} ({exc.strerror}); pass another --port"
        ) from None
    sock.listen(128)
    return sock


def serve(
    session: str | os.PathLike[str],
    *,
    domain: str | None = None,
    task: Task | None = None,
    port: int = 8000,
    open_browser: bool = True,
    seed: int | None = None,
    announce: Callable[[str], None] | None = None,
) -> None:
    """Serve the teaching console for ``session`` on ``http://127.0.0.1:port/`` until stopped.

    Parameters
    ----------
    session : path
        The session file; created when it does not exist, resumed (in its own domain) when it
        does.
    domain : str, optional
        The domain of a new session: ``"obstacle"`` (the default), ``"highway"``,
        ``"minigrid"`` or ``"minigrid-empty"``; when given for an existing file, it must be
        the file's.
    task : Task, optional
        A task of your own to teach instead (its ``make_env`` must render ``"rgb_array"``
        frames); the session's domain is its name.
    port : int, default 8000
        The port; 0 picks a free one.
    open_browser : bool, default True
        Open the page in the default browser once the server listens.
    seed : int, optional
        Root seed of a new session (ignored when resuming one).
    announce : callable, optional
        Called with the page's address once the server listens (the CLI prints it).

    Notes
    -----
    The session file is opened (and refused, if it cannot be used) before the server listens;
    the page is then served at once, while the console is built: the domain's environment and
    the policy refitted on the stored demonstrations. A request of the API waits for it. What
    the first page waits for is measured in ``benchmarks/console_startup.py``.
    """
    import uvicorn

    _check_port(port)
    # The console renders frames for the page and never opens a window: without a display,
    # SDL (pygame, under highway-env) would look for one and print an error that is not one.
    os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
    with _sigterm_as_interrupt():
        # Refused first when another server holds the session, or the domain's extra is missing.
        store, chosen = open_store(session, domain=domain, task=task, seed=seed)
        starting = _Starting(view_for(chosen).page, lambda: console_for(store, chosen))
        sock: socket.socket | None = None
        try:
            sock = _bind(port)
            server = uvicorn.Server(server_config(create_app(starting)))
            # The page is served from here on; the console (the environment, and the policy
            # refitted on the stored demonstrations) is built meanwhile.
            starting.start(on_failure=lambda: setattr(server, "should_exit", True))
            url = f"http://{HOST}:{sock.getsockname()[1]}/"
            if announce is not None:
                announce(url)
            if open_browser:
                threading.Timer(0.5, webbrowser.open, args=(url,)).start()
            server.run(sockets=[sock])
            if starting.error is not None:
                raise starting.error
        finally:
            _close(starting, store, sock)


def _close(starting: _Starting, store: Any, sock: socket.socket | None) -> None:
    """Close the console (once built: a trial left running is stored as interrupted), then its
    session file and the socket."""
    try:
        console = starting.wait()
        if console is not None:
            console.close()
    finally:
        store.close()
        if sock is not None:
            sock.close()
        sys.stdout.flush()


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """Within, SIGTERM stops the server as Ctrl-C does (``KeyboardInterrupt``, then clean-up).

    uvicorn stops gracefully on SIGTERM, then raises the signal again with the handler it found;
    with the default one the process would die there, before the session is closed.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
