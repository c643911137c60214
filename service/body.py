"""JSON bodies: passed through the server unparsed (OffLoopRoute), validated in a worker
process (validate_body).

A 3 MB plan request is ~150k model objects; validating it on the event loop held `/healthz`
for seconds, and on a thread of the server's still for 76-125 ms (one GIL). `OffLoopRoute`
keeps FastAPI's declaration of the endpoint (so the OpenAPI document is FastAPI's own) but
gives the endpoint the raw bytes, which it sends to a worker (service.runner).

The cyclic garbage collector is paused while a body is validated: a validated request is a
tree (nothing for the collector to find), and the full collections its growth would trigger
each walk every live object (measured: 0.5 s pauses with four 3 MB bodies in flight, 0.02 s
with the collector paused)."""

from __future__ import annotations

import gc
import json
from contextlib import contextmanager
from typing import Any, TypeVar

import orjson
import pydantic
from fastapi import Request
from fastapi.exceptions import RequestValidationError
from fastapi.routing import APIRoute
from starlette.responses import Response

Model = TypeVar("Model", bound=pydantic.BaseModel)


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


@contextmanager
def collector_paused():
    """The cyclic collector off while inside (a worker process runs one job at a time)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def validate_body(model: type[Model], raw: bytes) -> Model:
    """The model from the raw body; RequestValidationError (422, errors[] with `loc` from
    "body") for anything wrong, JSON syntax, depth and encoding included.

    orjson, then pydantic on the Python objects (as FastAPI itself does): for 3 MB, ~20 ms
    for orjson's parser against ~70 ms for the stdlib's and ~0.1 s for pydantic's own
    (measured). What orjson refuses goes to the stdlib, which reads NaN and Infinity so that
    validation names the field that holds them."""
    try:
        with collector_paused():
            try:
                document = orjson.loads(raw)
            except orjson.JSONDecodeError:
                document = json.loads(raw)
    except (ValueError, RecursionError) as error:  # syntax, encoding (UnicodeDecodeError), depth
        raise RequestValidationError(
            [{"type": "json_invalid", "loc": ("body",), "msg": f"Invalid JSON: {error}"}]
        ) from None
    try:
        with collector_paused():
            return model.model_validate(document)
    except pydantic.ValidationError as error:
        raise RequestValidationError(
            [
                {"type": e["type"], "loc": ("body", *e["loc"]), "msg": e["msg"]}
                for e in error.errors(include_url=False)
            ]
        ) from None


class RawBody(bytes):
    """A request body as it arrived. The route's declared model is what a worker validates
    it against, and what the OpenAPI document shows."""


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
