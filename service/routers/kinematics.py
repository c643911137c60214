"""POST /v1/kinematics: in a pool of its own, so it never waits behind (or is refused for)
plans."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body, Request
from starlette.responses import Response

from schemas import KinematicsRequest, KinematicsResponse

from ..body import OffLoopRoute, raw
from ..openapi_examples import kinematics_examples
from ..problems import problem_responses

router = APIRouter(prefix="/v1", tags=["kinematics"], route_class=OffLoopRoute)


@router.post(
    "/kinematics",
    operation_id="kinematics",
    response_model=KinematicsResponse,
    responses=problem_responses(400, 408, 413, 415, 422, 503, 504),
)
async def kinematics(
    body: Annotated[KinematicsRequest, Body(openapi_examples=kinematics_examples())],
    request: Request,
) -> Response:
    """Tool poses, T_R, J_R / J_RD / J_RP and J_R's singular values at one configuration."""
    urdf_limits = request.app.state.settings.urdf_limits()
    payload = await request.app.state.kinematics.run("kinematics", raw(body), urdf_limits)
    return Response(payload, media_type="application/json")
