"""The console's HTTP edge: its one error shape, and uvicorn's HTTP/1.1 protocol speaking it.

Every reply the console gives to a request it refuses is ``{"error": {"status", "code",
"message", "field"}}`` (``docs/console-api.md``), including a request uvicorn cannot parse at all
(a malformed request line or header, a negative or textual ``Content-Length``, no ``Host``),
which uvicorn itself would answer in plain text.
"""

from __future__ import annotations

import json
from typing import Any

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol

__all__ = ["MAX_ERROR_TEXT", "ConsoleH11Protocol", "clip", "error_body"]

#: Longest text of an error reply's ``message`` and ``field``; longer ones are cut short.
MAX_ERROR_TEXT = 300


def clip(text: str) -> str:
    """``text``, cut to :data:`MAX_ERROR_TEXT` characters with a note of its full length."""
    if len(text) <= MAX_ERROR_TEXT:
        return text
    return f"{text[:MAX_ERROR_TEXT]}... ({len(text)} characters in all)"


def error_body(status: int, code: str, message: str, field: str | None = None) -> dict[str, Any]:
    """The console's one error reply: ``{"error": {"status", "code", "message", "field"}}``."""
    return {
        "error": {
            "status": status,
            "code": code,
            "message": clip(message),
            "field": None if field is None else clip(str(field)),
        }
    }


class _Refusals:
    """An ``h11.Connection`` that keeps why it refused the last request (for the error reply)."""

    def __init__(self, conn: h11.Connection) -> None:
        self._conn = conn
        self.reason = ""

    def next_event(self) -> Any:
        try:
            return self._conn.next_event()
        except h11.RemoteProtocolError as exc:
            self.reason = str(exc)
            raise

    def __getattr__(self, name: str) -> Any:
        return getattr(self._conn, name)


class ConsoleH11Protocol(H11Protocol):
    """uvicorn's h11 protocol, answering a request it cannot parse in the console's JSON shape."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.conn = _Refusals(self.conn)  # type: ignore[assignment]

    def send_400_response(self, msg: str) -> None:
        """Answer 400 ``bad_request`` with what h11 found wrong, then close the connection."""
        reason = getattr(self.conn, "reason", "") or msg
        body = json.dumps(
            error_body(
                400,
                "bad_request",
                f"the request is not valid HTTP/1.1 ({reason}); nothing was changed",
            )
        ).encode("utf-8")
        headers = [
            (b"content-type", b"application/json"),
            (b"content-length", str(len(body)).encode("ascii")),
            (b"connection", b"close"),
        ]
        for event in (
            h11.Response(status_code=400, headers=headers, reason=b"Bad Request"),
            h11.Data(data=body),
            h11.EndOfMessage(),
        ):
            self.transport.write(self.conn.send(event) or b"")
        self.transport.close()
