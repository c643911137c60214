"""GET /v1/robots: the built-in catalog, listed by a kinematics worker (the server process
imports no solver: its models are the workers')."""

from __future__ import annotations

from fastapi import APIRouter, Request
from starlette.responses import Response

from schemas import CatalogEntry

router = APIRouter(prefix="/v1", tags=["robots"])


@router.head("/robots", include_in_schema=False)  # HEAD wherever GET is (RFC 9110)
@router.get("/robots", operation_id="listRobots", response_model=list[CatalogEntry])
async def list_robots(request: Request) -> Response:
    """The catalog: usable as {"catalog": name} in a robot's description."""
    listing = await request.app.state.kinematics.run("robots")
    return Response(listing, media_type="application/json")
