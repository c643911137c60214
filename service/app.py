"""The ASGI app: `uvicorn service.app:app`."""

from __future__ import annotations

from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

from .problems import install_problem_handlers, use_problem_media_type
from .routers import health, kinematics, plan, robots
from .warmup import warm_up


@asynccontextmanager
async def lifespan(app: FastAPI):
    warm_up()
    app.state.ready = True
    yield


app = FastAPI(
    title="Tandem",
    version="0.1.0",
    description="Relative-motion trajectories for two cooperating robot arms (Lewis's relative Jacobian).",
    lifespan=lifespan,
)
install_problem_handlers(app)
for module in (health, robots, kinematics, plan):
    app.include_router(module.router)


def _openapi() -> dict:
    if app.openapi_schema is None:
        schema = get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes)
        app.openapi_schema = use_problem_media_type(schema)
    return app.openapi_schema


app.openapi = _openapi
