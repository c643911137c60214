"""RFC 9457 problem+json for every error path."""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from http import HTTPStatus
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import SQLAlchemyError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.responses import Response
from starlette.routing import Match, Route

from schemas import FieldError, Problem
from schemas.plan import ABSOLUTE_TYPES, TASK_TYPES
from schemas.problem import problem_type
from schemas.robot import DESCRIPTION_KEYS
from solver.errors import DeadlineExceeded, InvalidInput

from .body import BodyTimedOut, UnsupportedMediaType
from .observability import REJECTIONS
from .runner import NotReady, QueueFull
from .validation import InvalidBody

PROBLEM_MEDIA_TYPE = "application/problem+json"


def problem_response(
    status: int,
    detail: str,
    errors: list[FieldError] | None = None,
    headers: dict | None = None,
    kind: str | None = None,
) -> JSONResponse:
    """A problem+json answer; its `type` is the kind's (schemas.problem.PROBLEM_KINDS), by
    default the status's."""
    title = HTTPStatus(status).phrase
    body = Problem(
        type=problem_type(status, kind), title=title, status=status, detail=detail, errors=errors
    )
    return JSONResponse(
        body.model_dump(exclude_none=True),
        status_code=status,
        media_type=PROBLEM_MEDIA_TYPE,
        headers=headers,
    )


def _field_path(loc) -> list[str | int]:
    """The field's path in the request, without the union tag pydantic inserts after a
    task's or an absolute constraint's index ("tasks", 0, "move", "speed" -> "tasks", 0,
    "speed")."""
    path: list[str | int] = []
    for part in loc:
        if (
            part in TASK_TYPES
            and len(path) >= 2
            and path[-2] == "tasks"
            and isinstance(path[-1], int)
        ):
            continue
        if (
            part in ABSOLUTE_TYPES
            and len(path) >= 2
            and path[-2] == "absolute"
            and isinstance(path[-1], int)
        ):
            continue  # an absolute constraint's union tag
        if (
            part in DESCRIPTION_KEYS
            and len(path) >= 2
            and path[-2] == "description"
            and path[-1] == part
        ):
            continue  # a description's union tag repeats its one key
        path.append(part if isinstance(part, int) else str(part))
    return path


def _field_errors(errors) -> list[FieldError]:
    return [FieldError(loc=_field_path(e["loc"]), msg=e["msg"]) for e in errors]


async def _validation_error(
    request: Request, exc: RequestValidationError | InvalidBody
) -> JSONResponse:
    errors = _field_errors(exc.errors())
    first = errors[0] if errors else None
    detail = (
        f"invalid input at {'.'.join(map(str, first.loc))}: {first.msg}"
        if first
        else "invalid input"
    )
    return problem_response(422, detail, errors)


async def _invalid_input(request: Request, exc: InvalidInput) -> JSONResponse:
    loc = ["body", *exc.loc]
    return problem_response(
        422,
        f"invalid input at {'.'.join(map(str, loc))}: {exc.msg}",
        [FieldError(loc=loc, msg=exc.msg)],
    )


def _allowed_methods(request: Request) -> str:
    """Every method some route of this path takes (Starlette's 405 names only the first
    route's, and GET and DELETE /v1/jobs/{id} are two routes)."""
    methods: set[str] = set()
    pending = list(request.app.routes)
    while pending:
        route = pending.pop()
        if isinstance(route, Route) and route.matches(request.scope)[0] != Match.NONE:
            methods |= route.methods or set()
        router = getattr(route, "original_router", None)  # FastAPI's included routers
        if router is not None:
            pending.extend(router.routes)
    return ", ".join(sorted(methods))


async def _http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
    detail = exc.detail if isinstance(exc.detail, str) else HTTPStatus(exc.status_code).description
    headers = getattr(exc, "headers", None)
    if exc.status_code == 405:
        headers = dict(headers or {})
        headers["Allow"] = _allowed_methods(request) or headers.get("Allow", "")
    return problem_response(exc.status_code, detail, headers=headers)


def refusal_response(exc: QueueFull | NotReady) -> JSONResponse:
    """The 503 of a full pool (queue-full) or of one still starting (not-ready)."""
    if isinstance(exc, NotReady):
        REJECTIONS.labels("not_ready").inc()
        return problem_response(
            503, f"{exc}; retry shortly", headers={"Retry-After": "1"}, kind="not-ready"
        )
    REJECTIONS.labels("queue_full").inc()
    return problem_response(
        503,
        f"the planner is busy ({exc}); retry shortly",
        headers={"Retry-After": "1"},
        kind="queue-full",
    )


async def _refused(request: Request, exc: QueueFull | NotReady) -> JSONResponse:
    return refusal_response(exc)


async def _store_error(request: Request, exc: SQLAlchemyError) -> JSONResponse:
    """The jobs' store failing (locked past its busy timeout, full, corrupt): 503, retry."""
    REJECTIONS.labels("store").inc()
    reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return problem_response(
        503, f"the jobs' store is unavailable ({reason}); retry later", headers={"Retry-After": "5"}
    )


async def _deadline(request: Request, exc: DeadlineExceeded) -> JSONResponse:
    REJECTIONS.labels("deadline").inc()
    return problem_response(504, f"{exc}; the work was stopped")


async def _unsupported_media_type(request: Request, exc: UnsupportedMediaType) -> JSONResponse:
    REJECTIONS.labels("media_type").inc()
    return problem_response(
        415,
        str(exc),
        [FieldError(loc=["header", "content-type"], msg=str(exc))],
        headers={"Accept": "application/json"},
    )


async def _body_timed_out(request: Request, exc: BodyTimedOut) -> JSONResponse:
    # The rest of the body is never read: the connection cannot be reused.
    return problem_response(408, str(exc), headers={"Connection": "close"})


def problem_of(error: BaseException) -> Problem:
    """The problem /v1/plan would answer for this error (a stored job's `problem`)."""
    status, errors = 500, None
    detail = "the worker process stopped while planning; see the server log"
    if isinstance(error, (RequestValidationError, InvalidBody)):
        status, errors = 422, _field_errors(error.errors())
        first = errors[0] if errors else None
        detail = f"invalid input at {'.'.join(map(str, first.loc))}: {first.msg}" if first else ""
    elif isinstance(error, InvalidInput):
        loc = ["body", *error.loc]
        status, errors = 422, [FieldError(loc=loc, msg=error.msg)]
        detail = f"invalid input at {'.'.join(map(str, loc))}: {error.msg}"
    elif isinstance(error, DeadlineExceeded):
        status, detail = 504, f"{error}; the work was stopped"
    return Problem(
        type=problem_type(status),
        title=HTTPStatus(status).phrase,
        status=status,
        detail=detail,
        errors=errors,
    )


def install_problem_handlers(app: FastAPI) -> None:
    """Handlers for the errors routes raise. Anything else is middleware.ServerErrors' (a
    handler for Exception here would sit in Starlette's ServerErrorMiddleware, which
    re-raises after answering: a second, plain-text traceback and a closed connection)."""
    handlers: dict[type[Exception], Callable[[Request, Any], Awaitable[Response]]] = {
        RequestValidationError: _validation_error,
        InvalidBody: _validation_error,  # a worker's (service.validation)
        InvalidInput: _invalid_input,
        StarletteHTTPException: _http_error,
        QueueFull: _refused,
        NotReady: _refused,
        SQLAlchemyError: _store_error,
        DeadlineExceeded: _deadline,
        UnsupportedMediaType: _unsupported_media_type,
        BodyTimedOut: _body_timed_out,
    }
    for error_type, handler in handlers.items():
        app.add_exception_handler(error_type, handler)


def problem_responses(*statuses: int) -> dict:
    """OpenAPI entries for a route's error responses (rewritten to problem+json)."""
    return {
        status: {"model": Problem, "description": HTTPStatus(status).phrase} for status in statuses
    }


def use_problem_media_type(schema: dict) -> dict:
    """Error responses in the OpenAPI document are problem+json, as served."""
    for path in schema.get("paths", {}).values():
        for operation in path.values():
            for status, response in operation.get("responses", {}).items():
                # every error is problem+json, also on routes whose answer is another type
                # (an event stream's 404)
                if str(status)[0] in "45" and response.get("content"):
                    response["content"] = {
                        PROBLEM_MEDIA_TYPE: {"schema": {"$ref": "#/components/schemas/Problem"}}
                    }
    schema.get("components", {}).get("schemas", {}).pop("HTTPValidationError", None)
    schema.get("components", {}).get("schemas", {}).pop("ValidationError", None)
    return schema
