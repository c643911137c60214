"""RFC 9457 problem details, with one problem type per kind of problem."""

from __future__ import annotations

from pydantic import BaseModel, Field

# Each kind of problem: its status and what it means. Its `type` is the URI reference
# /problems/<kind>, which the service serves as a page saying this (service.routers.docs).
PROBLEM_KINDS: dict[str, tuple[int, str]] = {
    "bad-request": (400, "The HTTP request itself is malformed (its request line or headers)."),
    "unauthenticated": (401, "The service needs `Authorization: Bearer <key>`; none was sent."),
    "forbidden": (403, "The bearer token is not one of the service's keys."),
    "not-found": (
        404,
        "No such path, or no such job (never created, past its retention, or another key's).",
    ),
    "method-not-allowed": (405, "The path takes other methods: the `Allow` header lists them."),
    "request-timeout": (408, "The request's headers or body did not arrive in time."),
    "body-too-large": (413, "The request body is over the service's byte limit."),
    "unsupported-media-type": (415, "The body must be `application/json`."),
    "quota": (
        429,
        "The caller's key holds its quota (queued and running jobs, stored bytes, or open "
        "event streams: `detail` says which); retry after `Retry-After` seconds.",
    ),
    "invalid-input": (
        422,
        "The body is not a valid request: `errors` names each offending field (`loc`) and "
        "what is wrong with it (`msg`). A valid request the arms cannot carry out is not a "
        "problem but a 200 trajectory with `status: failed`.",
    ),
    "server-error": (500, "An error of the service's own; it has been logged with its request id."),
    "not-ready": (503, "The service is still warming up; retry after `Retry-After` seconds."),
    "queue-full": (
        503,
        "Every worker is busy and the queue is full; retry after `Retry-After` seconds.",
    ),
    "unavailable": (
        503,
        "The service cannot take this now (stored jobs are off, the job store is full, or too "
        "many event streams are open: `detail` says which); retry after `Retry-After` seconds.",
    ),
    "deadline": (504, "The work ran past the service's deadline and was stopped."),
}
# The kind a status has where the error names none more specific (`queue-full` and
# `not-ready` are 503s by their cause).
KIND_OF_STATUS = {
    status: kind
    for kind, (status, _) in PROBLEM_KINDS.items()
    if kind not in ("queue-full", "not-ready")
}


def problem_type(status: int, kind: str | None = None) -> str:
    """The `type` URI reference of a problem of this kind (or of this status's kind)."""
    kind = kind or KIND_OF_STATUS.get(status)
    return f"/problems/{kind}" if kind in PROBLEM_KINDS else "about:blank"


class FieldError(BaseModel):
    loc: list[str | int] = Field(description="Path to the offending field, from the body root.")
    msg: str = Field(description="What is wrong with that field, in plain English.")


class Problem(BaseModel):
    type: str = Field(
        default="about:blank",
        description="URI reference of the problem type, one per kind of problem: "
        "'/problems/<kind>' (e.g. '/problems/invalid-input', '/problems/queue-full'), which "
        "the service serves as a page describing the kind; branch on it rather than on "
        "`detail`.",
    )
    title: str = Field(description="Short summary: the HTTP status's reason phrase.")
    status: int = Field(description="The HTTP status code of the response.")
    detail: str = Field(description="Explanation of this occurrence of the problem.")
    errors: list[FieldError] | None = Field(
        default=None,
        description="For invalid input: each offending field and what is wrong; absent otherwise.",
    )
