"""Liveness and readiness."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse, Response

from ..observability import metrics_payload
from ..problems import problem_response, problem_responses

router = APIRouter(tags=["health"])


@router.head("/healthz", include_in_schema=False)  # HEAD wherever GET is (RFC 9110)
@router.get("/healthz", operation_id="health")
async def healthz() -> dict:  # on the event loop: its latency is the loop's
    """200 while the process lives."""
    return {"status": "ok"}


@router.head("/readyz", include_in_schema=False)
@router.get("/readyz", operation_id="ready", responses=problem_responses(503))
async def readyz(request: Request) -> JSONResponse:
    """200 once the solver has been warmed up and can plan, and stored jobs can run; else
    503, with the reason."""
    start_error = getattr(request.app.state, "start_error", None)
    if start_error:
        return problem_response(503, start_error)
    if not getattr(request.app.state, "ready", False):
        return problem_response(503, "warming up", headers={"Retry-After": "1"}, kind="not-ready")
    jobs = getattr(request.app.state, "jobs", None)
    if jobs and jobs.runner.store_error:
        return problem_response(503, jobs.runner.store_error, headers={"Retry-After": "5"})
    return JSONResponse({"status": "ready"})


@router.head("/metrics", include_in_schema=False)
@router.get("/metrics", include_in_schema=False)
def metrics() -> Response:
    """Prometheus exposition (aggregated over worker processes when several run)."""
    payload, content_type = metrics_payload()
    return Response(payload, media_type=content_type)
