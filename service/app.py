"""The ASGI app: `uvicorn service.app:app` (or `python -m service`, which reads TANDEM_*)."""

from __future__ import annotations

import asyncio
import copy
import gc
import logging
import sys
from contextlib import asynccontextmanager
from http import HTTPStatus

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from sqlalchemy.exc import SQLAlchemyError

from .forkserver import stop_fork_server
from .jobs.database import store_url
from .jobs.runner import JobRunner, Jobs
from .jobs.store import JobStore
from .middleware import (
    BearerAuth,
    BodyLimit,
    BodyTimeout,
    PlanAdmission,
    ProblemCORS,
    RequestContext,
    ServerErrors,
)
from .observability import configure_logging
from .problems import (
    PROBLEM_MEDIA_TYPE,
    install_problem_handlers,
    problem_of,
    use_problem_media_type,
)
from .routers import docs, health, jobs, kinematics, plan, robots, viewer
from .runner import NotReady, Place, WorkPool
from .settings import Settings


def _require_bearer(schema: dict) -> dict:
    """With keys set, the document says so: a bearer scheme on every operation but the probes."""
    schema.setdefault("components", {}).setdefault("securitySchemes", {})["bearer"] = {
        "type": "http",
        "scheme": "bearer",
        "description": "a key whose SHA-256 is in TANDEM_API_KEYS",
    }
    refused = {
        str(status): {
            "description": HTTPStatus(status).phrase,
            "content": {PROBLEM_MEDIA_TYPE: {"schema": {"$ref": "#/components/schemas/Problem"}}},
        }
        for status in (401, 403)
    }
    for path, operations in schema.get("paths", {}).items():
        if BearerAuth.is_open(path):
            continue
        for operation in operations.values():
            operation["security"] = [{"bearer": []}]
            operation.setdefault("responses", {}).update(copy.deepcopy(refused))
    return schema


# The event loop shares the GIL with the threads that wait on the workers' pipes and copy
# their bytes: a 0.5 ms switch interval (CPython's default is 5 ms) hands it back sooner.
SWITCH_INTERVAL = 0.0005


def _work_pools(settings: Settings) -> tuple[WorkPool, ...]:
    """Planning (short plans, then long ones: two lanes by the admission's estimate),
    kinematics, the checks before the planning queue (service.runner), and the stored jobs'
    planning when they are on. The short plans' and the checks' workers start with the
    service (every plan needs them); the others at their first request."""
    level, deadline = settings.log_level, settings.deadline
    job_pool = (
        (WorkPool(settings.job_workers, 0, settings.job_deadline, "jobs", "plan", level, False),)
        if settings.job_workers
        else ()
    )
    return (
        WorkPool(settings.plan_threads, settings.queue_size, deadline, "plan", "plan", level),
        WorkPool(
            settings.kinematics_threads, 16, deadline, "kinematics", "kinematics", level, False
        ),
        WorkPool(settings.parse_threads, 16, deadline, "check", "check", level),
        WorkPool(
            settings.long_plan_threads,
            settings.long_queue_size,
            deadline,
            "long plans",
            "plan",
            level,
            False,
        ),
        *job_pool,
    )


def open_job_store(settings: Settings) -> JobStore:
    """The jobs' store (TANDEM_JOBS_DB); RuntimeError naming the setting if it cannot open."""
    try:
        return JobStore(settings.jobs_db, settings.store_limits())
    except (OSError, SQLAlchemyError) as error:
        shown = store_url(settings.jobs_db).render_as_string(hide_password=True)
        reason = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise RuntimeError(
            f"TANDEM_JOBS_DB={shown}: cannot open the jobs' store ({reason}); give a "
            "writable file, ':memory:', or a PostgreSQL URL that the service can reach"
        ) from None


def _jobs(settings: Settings, store: JobStore, pool: WorkPool) -> Jobs:
    """The store and the runner that plans its queued jobs in `pool`."""
    limits = settings.plan_limits()
    runner = JobRunner(store, pool, limits, settings.job_workers, plan.record_plan, problem_of)
    return Jobs(store, runner)


@asynccontextmanager
async def _lifespan(app: FastAPI):
    settings = app.state.settings
    store = open_job_store(settings) if settings.job_workers else None  # before any worker
    pools = _work_pools(settings)
    app.state.runner, app.state.kinematics, app.state.checker, app.state.long_runner = pools[:4]
    app.state.jobs = _jobs(settings, store, pools[4]) if store else None
    coming_up = asyncio.create_task(_come_up(app, pools))  # serving (503 not-ready) meanwhile
    yield
    app.state.ready = False
    starting = not coming_up.done()
    if starting:
        coming_up.cancel()
    elif app.state.jobs:
        await app.state.jobs.runner.stop()
    if app.state.jobs:
        app.state.jobs.stop_listening()
        app.state.jobs.store.close()
    for pool in pools:
        pool.shutdown()
    if starting:  # its threads still wait on the fork server
        stop_fork_server()


async def _come_up(app: FastAPI, pools: tuple[WorkPool, ...]) -> None:
    """Ready (/readyz 200) once every pool's workers are warm, however long a busy machine
    takes; until then the routes that need a worker answer 503 not-ready. A worker that
    fails to start leaves the service unready for good: /readyz names the error (an
    orchestrator's startup probe then replaces the process) and the log has its traceback."""
    try:
        for pool in pools:  # the workers warm up in parallel
            await asyncio.to_thread(pool.wait_ready)
    except Exception as error:
        logging.getLogger("tandem").exception("a worker process failed to start")
        app.state.start_error = f"a worker process failed to start: {error}"
        return
    if app.state.jobs:
        app.state.jobs.runner.start()
        app.state.jobs.listen()
    # What start-up built lives as long as the process: keep it out of every collection.
    gc.collect()
    gc.freeze()
    app.state.ready = True


def _use_own_openapi(app: FastAPI, settings: Settings) -> None:
    """Error responses as problem+json; the bearer scheme when keys are set."""

    def openapi() -> dict:
        if app.openapi_schema is None:
            schema = get_openapi(
                title=app.title, version=app.version, description=app.description, routes=app.routes
            )
            schema = use_problem_media_type(schema)
            app.openapi_schema = _require_bearer(schema) if settings.api_keys else schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]  # FastAPI's documented way


def _plan_place(app: FastAPI) -> Place:
    """A place in the short plans' lane (service.middleware.PlanAdmission)."""
    runner = getattr(app.state, "runner", None)
    if runner is None:  # before the lifespan built the pools
        raise NotReady("the planning workers are not started yet")
    return runner.take_place()


def _add_middleware(app: FastAPI, settings: Settings) -> None:
    # add_middleware puts each outside the ones before it: listed innermost first.
    app.add_middleware(ServerErrors)
    app.add_middleware(BodyLimit, limit=settings.max_body_bytes)
    app.add_middleware(BodyTimeout, seconds=settings.body_timeout)
    app.add_middleware(PlanAdmission, take_place=lambda: _plan_place(app))
    app.add_middleware(
        BearerAuth, digests=settings.api_key_digests, admin=settings.admin_key_digests
    )
    if settings.cors_origins:  # closed by default: no CORS headers, browsers keep to same-origin
        app.add_middleware(
            ProblemCORS,
            allow_origins=list(settings.cors_origins),
            allow_methods=["GET", "HEAD", "POST", "DELETE"],  # DELETE: cancel a job
            allow_headers=["authorization", "content-type", "x-request-id"],
            expose_headers=["x-request-id"],
        )
    app.add_middleware(RequestContext)


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings.from_env()
    sys.setswitchinterval(SWITCH_INTERVAL)
    configure_logging(settings.log_level)
    app = FastAPI(
        title="Tandem",
        version="0.1.0",
        description="Relative-motion trajectories for two cooperating robot arms (Lewis's relative "
        "Jacobian).",
        lifespan=_lifespan,
        docs_url=None,  # routers.docs serves /docs from vendored assets (no CDN)
        redoc_url=None,
    )
    app.state.settings = settings
    install_problem_handlers(app)
    for module in (health, robots, kinematics, plan):
        app.include_router(module.router)
    app.include_router(jobs.submit)
    app.include_router(jobs.router)
    app.include_router(viewer.api)
    app.include_router(viewer.page)
    app.include_router(docs.router)
    _use_own_openapi(app, settings)
    _add_middleware(app, settings)
    return app


app = create_app()
