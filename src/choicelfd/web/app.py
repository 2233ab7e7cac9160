"""The teaching console's web server: a small FastAPI app over a :class:`TeachingConsole`.

The server is the single source of truth; the page only draws what it is sent and posts the
teacher's keys. It listens on 127.0.0.1 only. Endpoints (all JSON):

=========================  ====================================================================
``GET  /api/state``        everything the page shows (phase, robot, trajectory, request, counters)
``GET  /api/map``          the policy over a grid: labels, where it would ask, demonstrations
``GET  /api/records``      what the session file holds (demonstrations, steps, trials)
``GET  /api/export``       the session as a ``choicelfd-trials`` JSON Lines library (a download)
``POST /api/reset``        ``{}``: start a new trial
``POST /api/step``         ``{}``: advance one step (the robot acts, or stops and asks)
``POST /api/demonstrate``  ``{"action": "L", "request": "3-7"}``: answer the open request
``POST /api/correct``      ``{"action": "R", "step": 41}``: correct the last autonomous step
``POST /api/options``      ``{"enabled": false}``: switch option classes off (or on)
=========================  ====================================================================

Every POST answers with the new state. A refused message gets HTTP 4xx with
``{"error": {"code": ..., "message": ..., "field": ...}}`` and changes nothing: 400 for a body
that is not a JSON object or has unknown fields, 415 for a body that is not sent as
``application/json``, 422 for a bad value (an unknown action), 409 for a message out of turn.
A demonstration or correction is committed to the session file before the reply is sent.
"""

from __future__ import annotations

import json
import logging
import os
import socket
import sys
import threading
import webbrowser
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

try:
    from fastapi import FastAPI, Request
    from fastapi.concurrency import run_in_threadpool
    from fastapi.responses import FileResponse, JSONResponse, PlainTextResponse
    from fastapi.staticfiles import StaticFiles
    from starlette.middleware.trustedhost import TrustedHostMiddleware
except ImportError as exc:  # pragma: no cover - only without the extra
    raise ImportError(
        "the teaching console needs the web extra: pip install 'choicelfd[web]'"
    ) from exc

from choicelfd.web.console import BadInput, ConsoleError, TeachingConsole
from choicelfd.web.session import SessionStore

__all__ = ["HOST", "create_app", "serve"]

logger = logging.getLogger(__name__)

#: The only address the console listens on: it is a local tool, not a public service.
HOST = "127.0.0.1"


def _static_dir() -> Path:
    return Path(str(resources.files("choicelfd.web").joinpath("static")))


def create_app(console: TeachingConsole) -> FastAPI:
    """The FastAPI application serving ``console``."""
    app = FastAPI(title="choicelfd teaching console", docs_url=None, redoc_url=None)
    # A page on another site must not be able to reach the console through DNS rebinding.
    app.add_middleware(TrustedHostMiddleware, allowed_hosts=[HOST, "localhost"])
    static = _static_dir()
    app.mount("/static", StaticFiles(directory=static), name="static")

    @app.exception_handler(ConsoleError)
    async def _refused(request: Request, exc: ConsoleError) -> JSONResponse:
        logger.info("refused %s %s: %s", request.method, request.url.path, exc.message)
        return JSONResponse(exc.to_json(), status_code=exc.status)

    async def body(request: Request, fields: tuple[str, ...]) -> dict[str, Any]:
        """The JSON object of a POST, with only ``fields``; raises a ConsoleError otherwise."""
        ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
        if ctype != "application/json":
            raise BadInput(
                "unsupported_media_type",
                f"send the message as JSON with Content-Type: application/json; got "
                f"{ctype or 'no content type'!r}",
                status=415,
            )
        raw = await request.body()
        try:
            data = json.loads(raw.decode("utf-8")) if raw.strip() else {}
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise BadInput(
                "malformed", f"the message is not valid JSON: {exc}", status=400
            ) from None
        if not isinstance(data, dict):
            raise BadInput(
                "malformed",
                f"the message must be a JSON object; got {type(data).__name__}",
                status=400,
            )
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

    async def run(fn: Callable[..., Any], *args: Any) -> Any:
        return await run_in_threadpool(fn, *args)

    @app.get("/", include_in_schema=False)
    async def index() -> FileResponse:
        return FileResponse(static / "index.html", headers={"Cache-Control": "no-store"})

    @app.get("/api/state")
    async def get_state() -> Any:
        return await run(console.state)

    @app.get("/api/map")
    async def get_map() -> Any:
        return await run(console.policy_map)

    @app.get("/api/records")
    async def get_records() -> Any:
        return await run(console.records)

    @app.get("/api/export")
    async def get_export() -> PlainTextResponse:
        text = await run(lambda: console.store.to_library().dumps())
        name = console.store.path.with_suffix(".jsonl").name
        return PlainTextResponse(
            text,
            media_type="application/x-ndjson",
            headers={"Content-Disposition": f'attachment; filename="{name}"'},
        )

    @app.post("/api/reset")
    async def post_reset(request: Request) -> Any:
        await body(request, ())
        return await run(console.reset)

    @app.post("/api/step")
    async def post_step(request: Request) -> Any:
        await body(request, ())
        return await run(console.step)

    @app.post("/api/demonstrate")
    async def post_demonstrate(request: Request) -> Any:
        data = await body(request, ("action", "request"))
        return await run(console.demonstrate, data["action"], data["request"])

    @app.post("/api/correct")
    async def post_correct(request: Request) -> Any:
        data = await body(request, ("action", "step"))
        return await run(console.correct, data["action"], data["step"])

    @app.post("/api/options")
    async def post_options(request: Request) -> Any:
        data = await body(request, ("enabled",))
        return await run(console.set_options, data["enabled"])

    return app


def _bind(port: int) -> socket.socket:
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise ValueError(f"port must be an integer in 0-65535 (0: any free port); got {port!r}")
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
    port: int = 8000,
    open_browser: bool = True,
    seed: int | None = None,
    announce: Callable[[str], None] | None = None,
) -> None:
    """Serve the teaching console for ``session`` on ``http://127.0.0.1:port/`` until stopped.

    Parameters
    ----------
    session : path
        The session file; created when it does not exist, resumed when it does.
    port : int, default 8000
        The port; 0 picks a free one.
    open_browser : bool, default True
        Open the page in the default browser once the server listens.
    seed : int, optional
        Root seed of a new session (ignored when resuming one).
    announce : callable, optional
        Called with the page's address once the server listens (the CLI prints it).
    """
    import uvicorn

    sock = _bind(port)
    store = SessionStore(session, seed=seed)
    try:
        console = TeachingConsole(store)
        app = create_app(console)
        url = f"http://{HOST}:{sock.getsockname()[1]}/"
        if announce is not None:
            announce(url)
        if open_browser:
            threading.Timer(0.5, webbrowser.open, args=(url,)).start()
        config = uvicorn.Config(app, log_level="warning", access_log=False, lifespan="off")
        uvicorn.Server(config).run(sockets=[sock])
    finally:
        store.close()
        sock.close()
        sys.stdout.flush()
