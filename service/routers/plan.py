"""POST /v1/plan."""

from __future__ import annotations

from fastapi import APIRouter

from schemas import Comparison, PlanRequest, Trajectory
from solver.plan import compare as compare_modes
from solver.plan import plan as plan_trajectory

from ..problems import problem_responses

router = APIRouter(prefix="/v1", tags=["plan"])


@router.post("/plan", responses=problem_responses(422))
def plan(request: PlanRequest) -> Trajectory:
    """A relative task sequence -> a timed joint trajectory for both arms. An unreachable
    task is a 200 with `status: failed` and a `reason`, not an HTTP error."""
    return plan_trajectory(request)


@router.post("/compare", responses=problem_responses(422))
def compare(request: PlanRequest) -> Comparison:
    """The same request in both modes (`mode` is ignored): both trajectories and a table of
    their metrics side by side (task error, joint-limit violation, clearances, joint path
    length, duration, compute time)."""
    return compare_modes(request)
