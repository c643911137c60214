"""uvicorn's HTTP/1.1 protocol (h11) with three changes: a request's headers must arrive within
a time limit (uvicorn times idle keep-alive connections only, so a client trickling header
bytes held its connection forever), its protocol errors are problem+json like every other
error, and a request with both Content-Length and Transfer-Encoding closes its connection
once answered."""

from __future__ import annotations

import asyncio
import functools
import json
import threading

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol

from schemas.problem import problem_type

from .problems import PROBLEM_MEDIA_TYPE

# Set when uvicorn begins its graceful shutdown (it shuts every connection down first): open
# event streams end then, instead of holding the shutdown up to its timeout.
SHUTTING_DOWN = threading.Event()


def _problem_bytes(status: int, title: str, detail: str) -> bytes:
    return json.dumps(
        {"type": problem_type(status), "title": title, "status": status, "detail": detail}
    ).encode()


class ProblemH11Protocol(H11Protocol):
    def __init__(self, *args, header_timeout: float = 10.0, **kwargs):
        super().__init__(*args, **kwargs)
        self.header_timeout = header_timeout
        self._header_timer: asyncio.TimerHandle | None = None

    @classmethod
    def with_header_timeout(cls, seconds: float):
        """The protocol factory for uvicorn's `http=` option (picklable, for several workers)."""
        return functools.partial(cls, header_timeout=seconds)

    def shutdown(self) -> None:
        SHUTTING_DOWN.set()
        super().shutdown()

    def connection_made(self, transport) -> None:
        super().connection_made(transport)
        self._start_header_timer()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        self._start_header_timer()  # the next request's headers have the same time

    def handle_events(self) -> None:
        cycle = self.cycle
        super().handle_events()
        if self.cycle is not cycle:  # a request's headers were read
            self._stop_header_timer()
            names = {name for name, _ in self.headers}
            if b"content-length" in names and b"transfer-encoding" in names:
                # Framed by its Transfer-Encoding (h11), then the connection closes: what
                # follows on it is never read as another request (RFC 9112, 6.1).
                self.cycle.keep_alive = False

    def connection_lost(self, exc) -> None:
        self._stop_header_timer()
        super().connection_lost(exc)

    def _start_header_timer(self) -> None:
        self._stop_header_timer()
        if not self.transport.is_closing():
            self._header_timer = self.loop.call_later(self.header_timeout, self._headers_timed_out)

    def _stop_header_timer(self) -> None:
        if self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None

    def _headers_timed_out(self) -> None:
        self._header_timer = None
        if self.transport.is_closing() or (
            self.cycle is not None and not self.cycle.response_complete
        ):
            return
        if self.conn.their_state is h11.IDLE and not self.conn.trailing_data[0]:
            self.transport.close()  # nothing sent: an idle connection, closed quietly
            return
        self._send_problem(
            408,
            "Request Timeout",
            f"the request headers did not arrive within {self.header_timeout:g} s",
        )

    def send_400_response(self, msg: str) -> None:
        self._send_problem(400, "Bad Request", msg)

    def _send_problem(self, status: int, title: str, detail: str) -> None:
        body = _problem_bytes(status, title, detail)
        headers = [
            (b"content-type", PROBLEM_MEDIA_TYPE.encode()),
            (b"content-length", str(len(body)).encode()),
            (b"connection", b"close"),
        ]
        try:
            self.transport.write(
                self.conn.send(h11.Response(status_code=status, headers=headers, reason=title))
            )
            self.transport.write(self.conn.send(h11.Data(data=body)))
            self.transport.write(self.conn.send(h11.EndOfMessage()))
        except h11.LocalProtocolError:  # h11 will not send in this state: write the bytes
            head = f"HTTP/1.1 {status} {title}\r\n".encode() + b"".join(
                k + b": " + v + b"\r\n" for k, v in headers
            )
            self.transport.write(head + b"\r\n" + body)
        self.transport.close()
