"""A request body validated in a worker process: JSON, then its pydantic model. No FastAPI
here: the workers never import the web framework (a worker's start is on the first plan's
path), and the server answers InvalidBody as FastAPI's own RequestValidationError (422).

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

Model = TypeVar("Model", bound=pydantic.BaseModel)


class RawBody(bytes):
    """A request body as it arrived (service.body's OffLoopRoute). The route's declared model
    is what a worker validates it against, and what the OpenAPI document shows. Defined here:
    a worker unpickles it with each job, and must not import FastAPI to do so."""


class InvalidBody(Exception):
    """A body that is not the model's JSON: errors() as RequestValidationError's, each `loc`
    from "body"."""

    def __init__(self, errors: list[dict[str, Any]]):
        super().__init__(errors)
        self._errors = errors

    def errors(self) -> list[dict[str, Any]]:
        return self._errors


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
    """The model from the raw body; InvalidBody (422, errors[] with `loc` from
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
        raise InvalidBody(
            [{"type": "json_invalid", "loc": ("body",), "msg": f"Invalid JSON: {error}"}]
        ) from None
    try:
        with collector_paused():
            return model.model_validate(document)
    except pydantic.ValidationError as error:
        raise InvalidBody(
            [
                {"type": e["type"], "loc": ("body", *e["loc"]), "msg": e["msg"]}
                for e in error.errors(include_url=False)
            ]
        ) from None
