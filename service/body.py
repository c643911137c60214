"""JSON bodies: passed through the server unparsed (OffLoopRoute), validated in a worker
process (service.validation).

A 3 MB plan request is ~150k model objects; validating it on the event loop held `/healthz`
for seconds, and on a thread of the server's still for 76-125 ms (one GIL). `OffLoopRoute`
keeps FastAPI's declaration of the endpoint (so the OpenAPI document is FastAPI's own) but
gives the endpoint the raw bytes, which it sends to a worker (service.runner)."""

from __future__ import annotations

from typing import Any

from fastapi import Request
from fastapi.routing import APIRoute
from starlette.responses import Response

from .validation import RawBody


class UnsupportedMediaType(Exception):
    """A POST body that is not JSON (415)."""

    def __init__(self, content_type: str | None):
        super().__init__(
            f"the body must be application/json, not {content_type or 'without a content-type'}"
        )


class BodyTimedOut(Exception):
    """The client did not send its whole body in time (408)."""


def is_json(content_type: str | None) -> bool:
    media = (content_type or "").split(";", 1)[0].strip().lower()
    return media == "application/json" or (
        media.startswith("application/") and media.endswith("+json")
    )


def raw(body: object) -> RawBody:
    """The body an OffLoopRoute endpoint receives under its declared model's name."""
    assert isinstance(body, RawBody), "an OffLoopRoute passes the body unparsed"
    return body


class OffLoopRoute(APIRoute):
    """A JSON POST route whose endpoint gets the body unparsed (RawBody, under the body
    parameter's name) and hands it to a worker process: the server never parses, validates
    or serialises a request's JSON. The endpoint returns the worker's Response."""

    def get_route_handler(self):
        endpoint = self.endpoint
        body_name = self.dependant.body_params[0].name
        request_name = self.dependant.request_param_name

        async def handler(request: Request) -> Response:
            content_type = request.headers.get("content-type")
            if not is_json(content_type):
                raise UnsupportedMediaType(content_type)
            arguments: dict[str, Any] = {body_name: RawBody(await request.body())}
            if request_name:
                arguments[request_name] = request
            return await endpoint(**arguments)

        return handler
