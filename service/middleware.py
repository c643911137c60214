"""ASGI middleware: request ids and access log lines, metrics, and the body size limit."""

from __future__ import annotations

import logging
import time
import uuid

from .observability import LATENCY, REJECTIONS, REQUESTS, request_id
from .problems import problem_response

log = logging.getLogger("tandem.access")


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
                message["headers"] = list(message.get("headers", [])) + [(b"x-request-id", rid.encode("latin-1"))]
            await send(message)

        try:
            await self.app(scope, receive, send_with_id)
        finally:
            elapsed = time.perf_counter() - started
            route = scope.get("route")
            path = getattr(route, "path", None) or "unmatched"
            REQUESTS.labels(scope["method"], path, str(status["code"])).inc()
            LATENCY.labels(scope["method"], path).observe(elapsed)
            log.info("request", extra={"fields": {"method": scope["method"], "path": scope["path"], "route": path,
                                                  "status": status["code"], "duration_ms": round(elapsed * 1e3, 2)}})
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
            return await problem_response(413, f"request body is {int(declared)} bytes; the limit is {self.limit}")(scope, receive, send)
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
                    await problem_response(413, f"request body is over the {self.limit} byte limit")(scope, receive, send)
                return
            await send(message)

        await self.app(scope, limited_receive, guarded_send)
