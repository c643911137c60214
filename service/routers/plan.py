"""POST /v1/plan and POST /v1/compare: cheap refusals answered before the planning queue,
then planning in a worker process under the deadline (service.runner, service.work)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body, Request
from starlette.responses import Response

from schemas import Comparison, PlanRequest, Trajectory
from solver.request_limits import PlanLimits

from ..body import OffLoopRoute, RawBody, raw
from ..observability import PLAN_FAILURES, PLAN_SECONDS
from ..openapi_examples import plan_examples
from ..problems import problem_responses
from ..worker import PlanRecord

router = APIRouter(prefix="/v1", tags=["plan"], route_class=OffLoopRoute)
RESPONSES = problem_responses(400, 408, 413, 415, 422, 503, 504)
PLAN_BODY = Body(openapi_examples=plan_examples())


def plan_limits(request: Request) -> PlanLimits:
    return request.app.state.settings.plan_limits()


async def _planned(job: str, body: RawBody, request: Request) -> Response:
    """The body checked, then planned in its lane. Its place in the short plans' lane was
    taken before the body was read (service.middleware.PlanAdmission); a plan the admission
    expects to take more than TANDEM_LONG_PLAN_STEPS integration steps (both modes' for
    compare) gives it back and goes to the long plans' workers, so that a short plan never
    waits behind a long one."""
    state, limits = request.app.state, plan_limits(request)
    place = request.scope.get("state", {}).get("plan_place") or state.runner.take_place()
    try:
        steps = await state.checker.run("check_plan", body, limits)  # never behind plans
        if job == "compare":
            steps *= 2
        if steps > state.settings.long_plan_steps:
            place.abandon()
            payload, records = await state.long_runner.run(job, body, limits)
        else:
            payload, records = await state.runner.run(job, body, limits, place=place)
    finally:
        place.abandon()
    for record in records:
        record_plan(record)
    return Response(payload, media_type="application/json")


def record_plan(record: PlanRecord) -> None:
    """A plan's figures into the metrics (tandem_plan_seconds, tandem_plan_failures_total)."""
    mode, compute_time, failure_kind = record
    PLAN_SECONDS.labels(mode).observe(compute_time)
    if failure_kind is not None:
        PLAN_FAILURES.labels(mode, failure_kind).inc()


@router.post("/plan", operation_id="plan", response_model=Trajectory, responses=RESPONSES)
async def plan(body: Annotated[PlanRequest, PLAN_BODY], request: Request) -> Response:
    """A relative task sequence -> a timed joint trajectory for both arms. An unreachable
    task is a 200 with `status: failed` and a `reason`, not an HTTP error."""
    return await _planned("plan", raw(body), request)


@router.post("/compare", operation_id="compare", response_model=Comparison, responses=RESPONSES)
async def compare(body: Annotated[PlanRequest, PLAN_BODY], request: Request) -> Response:
    """The same request in both modes (`mode` is ignored): both trajectories and a table of
    their metrics side by side (task error, joint-limit violation, clearances, joint path
    length, duration, compute time)."""
    return await _planned("compare", raw(body), request)
