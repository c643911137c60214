"""JSON bodies parsed, validated and freed off the event loop, answers serialised off it.

A 3 MB plan request is ~150k model objects; validating it on the loop held `/healthz` for
seconds. `OffLoopRoute` keeps FastAPI's declaration of the endpoint (so the OpenAPI document
is FastAPI's own) but hands the raw bytes to the app's parse pool (`app.state.parser`), where
pydantic validates them, and serialises the returned model there too. The request's model
is also freed there: dropping ~700k objects costs tens of milliseconds wherever the last
reference goes.

The cyclic garbage collector is paused while a body is validated: a validated request is a
tree (nothing for the collector to find), and the full collections that its growth would
trigger each walk every live object while holding the GIL (measured: 0.5 s pauses with four
3 MB bodies in flight, 0.02 s with the collector paused)."""

from __future__ import annotations

import gc
import json
import threading
import traceback
import typing
from contextlib import contextmanager

import orjson
import pydantic
from fastapi import Request
from fastapi.exceptions import RequestValidationError
from fastapi.routing import APIRoute
from starlette.responses import Response


class UnsupportedMediaType(Exception):
    """A POST body that is not JSON (415)."""

    def __init__(self, content_type: str | None):
        super().__init__(f"the body must be application/json, not {content_type or 'without a content-type'}")


class BodyTimedOut(Exception):
    """The client did not send its whole body in time (408)."""


def is_json(content_type: str | None) -> bool:
    media = (content_type or "").split(";", 1)[0].strip().lower()
    return media == "application/json" or (media.startswith("application/") and media.endswith("+json"))


_paused = 0
_paused_lock = threading.Lock()


@contextmanager
def collector_paused():
    """gc.disable() for as long as any thread is inside (the collector is process-wide)."""
    global _paused
    with _paused_lock:
        _paused += 1
        gc.disable()
    try:
        yield
    finally:
        with _paused_lock:
            _paused -= 1
            if _paused == 0:
                gc.enable()


def validate_body(model: type[pydantic.BaseModel], raw: bytes) -> pydantic.BaseModel:
    """The model from the raw body; RequestValidationError (422, errors[] with `loc` from
    "body") for anything wrong, JSON syntax, depth and encoding included.

    orjson, then pydantic on the Python objects (as FastAPI itself does). A parser is one C
    call that holds the GIL for the whole document: for 3 MB, ~0.1 s for pydantic's own,
    ~70 ms for the stdlib's, ~20 ms for orjson's (measured), and the event loop waits that
    long. What orjson refuses goes to the stdlib, which reads NaN and Infinity so that
    validation names the field that holds them."""
    try:
        with collector_paused():
            try:
                document = orjson.loads(raw)
            except orjson.JSONDecodeError:
                document = json.loads(raw)
    except (ValueError, RecursionError) as error:  # syntax, encoding (UnicodeDecodeError), depth
        raise RequestValidationError([{"type": "json_invalid", "loc": ("body",), "msg": f"Invalid JSON: {error}"}]) from None
    try:
        with collector_paused():
            return model.model_validate(document)
    except pydantic.ValidationError as error:
        raise RequestValidationError(
            [{"type": e["type"], "loc": ("body", *e["loc"]), "msg": e["msg"]} for e in error.errors(include_url=False)]
        ) from None


class OffLoopRoute(APIRoute):
    """A JSON POST route whose body is parsed, validated and answered in the parse pool."""

    def get_route_handler(self):
        endpoint = self.endpoint
        hints = typing.get_type_hints(endpoint)
        body_name = self.dependant.body_params[0].name
        body_model = hints[body_name]
        request_name = self.dependant.request_param_name
        status_code = self.status_code or 200

        async def handler(request: Request) -> Response:
            content_type = request.headers.get("content-type")
            if not is_json(content_type):
                raise UnsupportedMediaType(content_type)
            raw = await request.body()
            parser = request.app.state.parser
            owned = [await parser.run(lambda _deadline: validate_body(body_model, raw))]  # model, then answer
            arguments = {body_name: owned[0]}
            if request_name:
                arguments[request_name] = request
            try:
                owned.append(await endpoint(**arguments))
                if isinstance(owned[-1], Response):
                    return owned[-1]
                payload = await parser.run(lambda _deadline: owned[-1].model_dump_json().encode())
                return Response(payload, status_code=status_code, media_type="application/json")
            except BaseException as error:
                traceback.clear_frames(error.__traceback__)  # finished frames let go of the model
                raise
            finally:
                arguments.clear()
                parser.pool.submit(owned.clear)  # the last references die in the pool

        return handler
