"""ASGI middleware: request ids and access log lines, metrics, bearer tokens, the body size
limit and time limit, and one problem+json 500 for whatever escapes a route."""

from __future__ import annotations

import asyncio
import hashlib
import hmac
import logging
import time
import uuid
from collections.abc import Callable

from starlette.datastructures import Headers
from starlette.middleware.cors import CORSMiddleware
from starlette.responses import Response

from .body import BodyTimedOut
from .observability import LATENCY, REJECTIONS, REQUESTS, metric_labels, request_id
from .problems import problem_response, refusal_response
from .runner import NotReady, Place, QueueFull

log = logging.getLogger("tandem.access")
errors_log = logging.getLogger("tandem.errors")


class RequestContext:
    """Echo or assign X-Request-ID, count and time every request, log one JSON line."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        headers = dict(scope.get("headers") or [])
        given = headers.get(b"x-request-id", b"").decode("latin-1")[:128]
        rid = given if given and given.isprintable() else uuid.uuid4().hex
        token = request_id.set(rid)
        started = time.perf_counter()
        status = {"code": 500}

        async def send_with_id(message):
            if message["type"] == "http.response.start":
                status["code"] = message["status"]
                message["headers"] = list(message.get("headers", [])) + [
                    (b"x-request-id", rid.encode("latin-1"))
                ]
            await send(message)

        try:
            await self.app(scope, receive, send_with_id)
        finally:
            elapsed = time.perf_counter() - started
            method, path = metric_labels(scope)
            REQUESTS.labels(method, path, str(status["code"])).inc()
            LATENCY.labels(method, path).observe(elapsed)
            log.info(
                "request",
                extra={
                    "fields": {
                        "method": scope["method"][:16],
                        "path": scope["path"][:256],
                        "route": path,
                        "status": status["code"],
                        "duration_ms": round(elapsed * 1e3, 2),
                    }
                },
            )
            request_id.reset(token)


class BodyLimit:
    """413 problem+json for a body over `limit` bytes, declared or streamed."""

    def __init__(self, app, limit: int):
        self.app = app
        self.limit = limit

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        headers = dict(scope.get("headers") or [])
        declared = headers.get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > self.limit:
            REJECTIONS.labels("body_too_large").inc()
            return await problem_response(
                413, f"request body is {int(declared)} bytes; the limit is {self.limit}"
            )(scope, receive, send)
        received = 0
        too_large = False

        async def limited_receive():
            # Past the limit the body is cut short; the app's answer is then replaced.
            nonlocal received, too_large
            message = await receive()
            if message["type"] == "http.request" and not too_large:
                received += len(message.get("body", b""))
                if received > self.limit:
                    too_large = True
                    return {"type": "http.request", "body": b"", "more_body": False}
            return message

        replaced = False

        async def guarded_send(message):
            nonlocal replaced
            if too_large:
                if not replaced:
                    replaced = True
                    REJECTIONS.labels("body_too_large").inc()
                    await problem_response(
                        413, f"request body is over the {self.limit} byte limit"
                    )(scope, receive, send)
                return
            await send(message)

        await self.app(scope, limited_receive, guarded_send)


class BodyTimeout:
    """A request's body must arrive within `seconds` of its headers: past that, the route's
    next read raises BodyTimedOut (answered 408, connection closed). Reads after the whole
    body (an event stream waiting for the client to leave) are not timed."""

    def __init__(self, app, seconds: float):
        self.app = app
        self.seconds = seconds

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        expires = asyncio.get_running_loop().time() + self.seconds
        body_complete = False

        async def timed_receive():
            nonlocal body_complete
            if body_complete:  # a read past the body waits for the disconnect (a stream's)
                return await receive()
            try:
                async with asyncio.timeout_at(expires):
                    message = await receive()
            except TimeoutError:
                REJECTIONS.labels("body_timeout").inc()
                raise BodyTimedOut(
                    f"the request body did not arrive within {self.seconds:g} s"
                ) from None
            body_complete = message["type"] != "http.request" or not message.get("more_body")
            return message

        await self.app(scope, timed_receive, send)


class ServerErrors:
    """Whatever escapes a route: one JSON log line and a 500 problem+json. The exception is
    not re-raised, so uvicorn neither prints a second, plain-text traceback nor closes the
    keep-alive connection."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        started = False

        async def watched_send(message):
            nonlocal started
            started = started or message["type"] == "http.response.start"
            await send(message)

        try:
            await self.app(scope, receive, watched_send)
        except Exception:
            errors_log.exception(
                "unhandled error",
                extra={"fields": {"method": scope["method"][:16], "path": scope["path"][:256]}},
            )
            if not started:  # else the response is cut short; uvicorn closes the connection
                await problem_response(500, "internal error; it has been logged")(
                    scope, receive, send
                )


def key_id(digest: bytes) -> str:
    """A key's id, what a job records as its owner: the first 16 hex digits of the key's
    SHA-256 (never the key)."""
    return digest[:8].hex()


class BearerAuth:
    """`Authorization: Bearer <key>` on every route but the open ones, when keys are set:
    401 without a token, 403 with a wrong one. Keys are held as SHA-256 digests and compared
    in constant time. An accepted key's id (`key_id`) and whether it is an admin key go to
    the request's state (`request.state.key_id`, `.admin`): the jobs' owner."""

    OPEN_PATHS = frozenset({"/healthz", "/readyz"})

    @classmethod
    def is_open(cls, path: str) -> bool:
        """The probes, and /viewer with its static assets (the page asks for the key)."""
        return path in cls.OPEN_PATHS or path == "/viewer" or path.startswith("/viewer/")

    def __init__(self, app, digests: tuple[bytes, ...], admin: frozenset[bytes] = frozenset()):
        self.app = app
        self.digests = digests
        self.admin = admin

    def _known(self, token: bytes) -> bytes | None:
        """The token's digest if it is a key's."""
        digest = hashlib.sha256(token).digest()
        matched = False
        for known in self.digests:  # every digest compared: the time does not tell which matched
            matched |= hmac.compare_digest(digest, known)
        return digest if matched else None

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or not self.digests or self.is_open(scope["path"]):
            return await self.app(scope, receive, send)
        authorization = dict(scope.get("headers") or []).get(b"authorization", b"")
        scheme, _, token = authorization.partition(b" ")
        if scheme.lower() != b"bearer" or not token.strip():
            REJECTIONS.labels("unauthenticated").inc()
            response = problem_response(
                401,
                "this service needs `Authorization: Bearer <key>`",
                headers={"WWW-Authenticate": 'Bearer realm="tandem"'},
            )
        elif (digest := self._known(token.strip())) is None:
            REJECTIONS.labels("forbidden").inc()
            response = problem_response(
                403,
                "the bearer token is not one of this service's keys",
                headers={"WWW-Authenticate": 'Bearer realm="tandem", error="invalid_token"'},
            )
        else:
            state = scope.setdefault("state", {})
            state["key_id"], state["admin"] = key_id(digest), digest in self.admin
            return await self.app(scope, receive, send)
        await response(scope, receive, send)


class PlanAdmission:
    """POST /v1/plan and /v1/compare take their place in the planner's queue first, before
    anything reads their body: refused (503 queue-full or not-ready, `Retry-After: 1`) at
    once when there is none, so a flood costs what its requests' headers cost, and never more
    requests than places get to the body's check. The place goes to the route
    (`request.scope["state"]["plan_place"]`), which plans in it; it is given back when the
    plan ends, or when the request does without planning."""

    PATHS = frozenset({"/v1/plan", "/v1/compare"})

    def __init__(self, app, take_place: Callable[[], Place]):
        self.app = app
        self.take_place = take_place

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or scope["method"] != "POST" or scope["path"] not in self.PATHS:
            return await self.app(scope, receive, send)
        try:
            place = self.take_place()
        except (QueueFull, NotReady) as refused:
            return await refusal_response(refused)(scope, receive, send)
        scope.setdefault("state", {})["plan_place"] = place
        try:
            await self.app(scope, receive, send)
        finally:
            place.abandon()


class ProblemCORS(CORSMiddleware):
    """Starlette's CORS, with its preflight refusals (a disallowed origin, method or header)
    as problem+json, like every other refusal here."""

    def preflight_response(self, request_headers: Headers) -> Response:
        response = super().preflight_response(request_headers)
        if response.status_code != 400:
            return response
        headers = {k: v for k, v in response.headers.items() if k.startswith("access-control-")}
        return problem_response(400, bytes(response.body).decode(), headers=headers)
