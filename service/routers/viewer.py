"""GET /viewer: the 3D viewer page and its assets (vendored: no CDN), the catalog's meshes
it draws, and POST /v1/scene, what it draws of a request and its trajectory (computed in
the kinematics pool, like /v1/kinematics)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, Body, HTTPException, Request
from starlette.responses import FileResponse, Response

from schemas.scene import Scene, SceneRequest

from ..body import OffLoopRoute, raw
from ..embed import viewer_folder
from ..openapi_examples import scene_examples
from ..problems import problem_responses
from .plan import plan_limits

PAGE_FILES = {  # what /viewer/assets/ serves, and its media type
    "viewer.js": "text/javascript",
    "viewer.css": "text/css",
    "tandem-three.js": "text/javascript",
}
CACHE = "public, max-age=3600"

page = APIRouter(tags=["viewer"])
api = APIRouter(prefix="/v1", tags=["viewer"], route_class=OffLoopRoute)


def _asset(name: str) -> Path:
    folder = viewer_folder()
    return folder / "vendor" / name if name == "tandem-three.js" else folder / name


@page.get(
    "/viewer",
    operation_id="viewer",
    response_class=Response,
    responses={200: {"content": {"text/html": {}}}},
)
def viewer() -> Response:
    """The viewer: paste or open a plan request (and a trajectory, or plan it here), then
    play it in 3D. Needs no network beyond this service."""
    html = (viewer_folder() / "index.html").read_bytes()
    return Response(html, media_type="text/html", headers={"cache-control": "no-cache"})


@page.get("/viewer/assets/{name}", include_in_schema=False)
def asset(name: str) -> FileResponse:
    if name not in PAGE_FILES:
        raise HTTPException(404, f"no asset {name!r}")
    return FileResponse(_asset(name), media_type=PAGE_FILES[name], headers={"cache-control": CACHE})


@page.get("/viewer/meshes/{path:path}", include_in_schema=False)
def mesh(path: str) -> FileResponse:
    """A catalog robot's mesh (solver/models/example-robot-data), as its URDF names it."""
    models = Path(str(resources.files("solver").joinpath("models"))).resolve()
    try:
        file = (models / path).resolve()
        found = file.is_relative_to(models / "example-robot-data") and file.is_file()
    except (ValueError, OSError):  # a NUL byte, a name too long: no such file
        found = False
    if not found:
        raise HTTPException(404, f"no mesh {path!r}")
    return FileResponse(
        file, media_type="application/octet-stream", headers={"cache-control": CACHE}
    )


@api.post(
    "/scene",
    operation_id="scene",
    response_model=Scene,
    responses=problem_responses(400, 408, 413, 415, 422, 503, 504),
)
async def scene(
    body: Annotated[SceneRequest, Body(openapi_examples=scene_examples())], request: Request
) -> Response:
    """What the viewer draws: the robots as URDF documents with their joints mapped, the
    obstacles and parts, the commanded paths, the closest approaches and the joints that
    come near a limit, for a plan request and (optionally) its trajectory."""
    payload = await request.app.state.kinematics.run("scene", raw(body), plan_limits(request))
    return Response(payload, media_type="application/json")
