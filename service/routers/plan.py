"""POST /v1/plan and POST /v1/compare: bodies validated off the event loop, cheap refusals
before the planning queue, planning in the worker pool under the deadline."""

from __future__ import annotations

from fastapi import APIRouter, Request

from schemas import Comparison, PlanRequest, Trajectory
from solver.plan import PlanLimits, prepare
from solver.plan import compare as compare_modes
from solver.plan import plan as plan_trajectory

from ..body import OffLoopRoute
from ..observability import PLAN_FAILURES, PLAN_SECONDS
from ..problems import problem_responses

router = APIRouter(prefix="/v1", tags=["plan"], route_class=OffLoopRoute)
RESPONSES = problem_responses(400, 408, 413, 415, 422, 503, 504)


def _limits(request: Request) -> PlanLimits:
    settings = request.app.state.settings
    return PlanLimits(max_steps=settings.max_steps, max_path_length=settings.max_path_length,
                      max_step_joints=settings.max_step_joints, max_points=settings.max_points, urdf=settings.urdf_limits())


def check_before_queueing(body: PlanRequest, limits: PlanLimits) -> None:
    """The refusals that need no planning (422 naming the field), answered in the parse pool
    so they never wait behind plans."""
    prepare(body, limits)


def _record(trajectory: Trajectory) -> None:
    PLAN_SECONDS.labels(trajectory.mode).observe(trajectory.metrics.compute_time)
    if trajectory.status == "failed":
        PLAN_FAILURES.labels(trajectory.mode, trajectory.failure.kind).inc()


@router.post("/plan", responses=RESPONSES)
async def plan(body: PlanRequest, request: Request) -> Trajectory:
    """A relative task sequence -> a timed joint trajectory for both arms. An unreachable
    task is a 200 with `status: failed` and a `reason`, not an HTTP error."""
    limits = _limits(request)
    await request.app.state.parser.run(lambda _deadline: check_before_queueing(body, limits))
    trajectory = await request.app.state.runner.run(lambda deadline: plan_trajectory(body, deadline, limits))
    _record(trajectory)
    return trajectory


@router.post("/compare", responses=RESPONSES)
async def compare(body: PlanRequest, request: Request) -> Comparison:
    """The same request in both modes (`mode` is ignored): both trajectories and a table of
    their metrics side by side (task error, joint-limit violation, clearances, joint path
    length, duration, compute time)."""
    limits = _limits(request)
    await request.app.state.parser.run(lambda _deadline: check_before_queueing(body, limits))
    comparison = await request.app.state.runner.run(lambda deadline: compare_modes(body, deadline, limits))
    _record(comparison.pinv)
    _record(comparison.hqp)
    return comparison
