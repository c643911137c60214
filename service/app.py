"""The ASGI app: `uvicorn service.app:app` (or `python -m service`, which reads TANDEM_*)."""

from __future__ import annotations

from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

from .middleware import BodyLimit, RequestContext
from .observability import configure_logging
from .problems import install_problem_handlers, use_problem_media_type
from .routers import health, kinematics, plan, robots
from .runner import PlanRunner
from .settings import Settings
from .warmup import warm_up


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings.from_env()
    configure_logging(settings.log_level)

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        app.state.runner = PlanRunner(settings.plan_threads, settings.queue_size, settings.deadline)
        warm_up()
        app.state.ready = True
        yield
        app.state.ready = False
        app.state.runner.shutdown()

    app = FastAPI(
        title="Tandem",
        version="0.1.0",
        description="Relative-motion trajectories for two cooperating robot arms (Lewis's relative Jacobian).",
        lifespan=lifespan,
    )
    app.state.settings = settings
    install_problem_handlers(app)
    for module in (health, robots, kinematics, plan):
        app.include_router(module.router)

    def openapi() -> dict:
        if app.openapi_schema is None:
            schema = get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes)
            app.openapi_schema = use_problem_media_type(schema)
        return app.openapi_schema

    app.openapi = openapi
    # Outermost first: the request context sees every response, the body limit every body.
    app.add_middleware(BodyLimit, limit=settings.max_body_bytes)
    app.add_middleware(RequestContext)
    return app


app = create_app()
