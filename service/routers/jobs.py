"""Stored jobs (API.md, "Long work: jobs"): POST queues a plan request (refused with the
same 422 as /v1/plan when it is bad), GET reads it back with its result, the event stream
follows its progress, DELETE cancels it, GET /v1/jobs lists the caller's. Everything is read
from the store, so any server process sharing it answers for any job. A job is its key's:
another key gets 404 (service.jobs.store.Caller)."""

from __future__ import annotations

import asyncio
import json
import time
import zlib
from collections.abc import AsyncIterator
from typing import Annotated

from fastapi import APIRouter, Body, Depends, HTTPException, Path, Query, Request
from fastapi.sse import EventSourceResponse, ServerSentEvent
from starlette.responses import Response, StreamingResponse

from schemas import PlanRequest
from schemas.jobs import Job, JobCreated, JobList, JobProgress

from ..body import OffLoopRoute, RawBody, raw
from ..jobs.runner import Jobs
from ..jobs.store import (
    CURSOR,
    FINISHED,
    LIST_PAGE,
    Caller,
    JobEvent,
    JobState,
    JobStoreFull,
    QuotaExceeded,
    read_cursor,
)
from ..jobs.watch import JobWatch
from ..observability import JOB_STREAMS
from ..openapi_examples import JOB_ID_EXAMPLES, plan_examples
from ..problems import problem_responses
from ..server import SHUTTING_DOWN
from .plan import plan_limits

submit = APIRouter(prefix="/v1", tags=["jobs"], route_class=OffLoopRoute)
router = APIRouter(prefix="/v1", tags=["jobs"])

EVENT_PERIOD = 1.0  # s between two progress events while no task finishes
MAX_STREAMS = 64  # event streams open at once per server process (TANDEM_STREAMS_PER_KEY each)
RESULT_SLICE = 64 * 1024  # stored (compressed) bytes a result's reader holds at a time
JOB_ID = Path(
    pattern=r"^[0-9a-f]{32}$",
    description="The job's id, as POST /v1/jobs gave it.",
    openapi_examples=JOB_ID_EXAMPLES,
)


def _jobs(request: Request):
    jobs = getattr(request.app.state, "jobs", None)
    if jobs is None:
        raise HTTPException(503, "stored jobs are off (TANDEM_JOB_WORKERS=0)")
    return jobs


def caller(request: Request) -> Caller:
    """The key the request carried (service.middleware.BearerAuth), as the jobs' owner."""
    state = request.scope.get("state", {})
    return Caller(state.get("key_id"), bool(state.get("admin")))


def _progress(state: JobState) -> JobProgress:
    return JobProgress(
        id=state.id,
        status=state.status,  # type: ignore[arg-type]  # the store writes only these
        stage=state.stage,  # type: ignore[arg-type]
        progress=state.progress,
        tasks_done=state.tasks_done,
        task_count=state.task_count,
        steps=state.steps,
        created=state.created,
        started=state.started,
        finished=state.finished,
    )


def _recorded(state: JobState, event: JobEvent) -> JobProgress:
    """A recorded event as a progress event: its fields, the job's times (started once it
    left the queue, finished once it ended)."""
    return JobProgress(
        id=state.id,
        status=event.status,  # type: ignore[arg-type]  # the store writes only these
        stage=event.stage,  # type: ignore[arg-type]
        progress=event.progress,
        tasks_done=event.tasks_done,
        task_count=event.task_count,
        steps=event.steps,
        created=state.created,
        started=None if event.status == "queued" else state.started,
        finished=state.finished if event.status in FINISHED else None,
    )


def _missing(job_id: str) -> HTTPException:
    return HTTPException(404, f"no job {job_id} (never created, past retention, or another key's)")


async def _state(request: Request, job_id: str) -> JobState:
    state = await asyncio.to_thread(_jobs(request).store.state, job_id, caller(request))
    if state is None:
        raise _missing(job_id)
    return state


@submit.post(
    "/jobs",
    operation_id="createJob",
    status_code=202,
    response_model=JobCreated,
    responses=problem_responses(400, 408, 413, 415, 422, 429, 503),
)
async def create_job(
    body: Annotated[PlanRequest, Body(openapi_examples=plan_examples())], request: Request
) -> Response:
    """Queue a plan request as a stored job: 202 and its id at once, the trajectory later at
    GET /v1/jobs/{id}. A bad request is refused here, with the 422 /v1/plan gives; a key
    over its quota gets 429, a full store 503."""
    jobs = _jobs(request)
    raw_body: RawBody = raw(body)
    await request.app.state.checker.run("check_plan", raw_body, plan_limits(request))
    try:
        job_id = await asyncio.to_thread(jobs.store.create, bytes(raw_body), caller(request))
    except QuotaExceeded as error:
        raise HTTPException(429, f"{error}; retry later", headers={"Retry-After": "5"}) from None
    except JobStoreFull as error:
        raise HTTPException(503, f"{error}; retry later", headers={"Retry-After": "5"}) from None
    jobs.runner.queued()
    return Response(
        JobCreated(id=job_id, status="queued").model_dump_json(),
        status_code=202,
        media_type="application/json",
        headers={"Location": f"/v1/jobs/{job_id}"},
    )


@router.get(
    "/jobs/{job_id}",
    operation_id="getJob",
    response_model=Job,
    responses=problem_responses(404, 503),
)
async def get_job(
    request: Request,
    job_id: str = JOB_ID,
    include_request: bool = Query(
        False,
        alias="request",
        description="Also return the plan request the job was made of.",
        openapi_examples={"with the request": {"summary": "For the viewer", "value": True}},
    ),
) -> Response:
    """A job's state, progress, and its trajectory once planned (or the problem that ended
    it)."""
    store = _jobs(request).store
    state = await _state(request, job_id)
    size = await asyncio.to_thread(store.result_size, job_id) if state.done else None
    plan_request = (
        await asyncio.to_thread(store.request, job_id, caller(request)) if include_request else None
    )
    head = _progress(state).model_dump_json().encode()[:-1] + b',"result":'
    tail = b"".join(
        [
            b',"problem":' + (state.problem.encode() if state.problem else b"null"),
            b',"request":' + (plan_request or b"null"),
            b"}",
        ]
    )
    if not size:
        return Response(head + b"null" + tail, media_type="application/json")
    jobs = _jobs(request)
    if jobs.result_readers >= request.app.state.settings.result_readers:
        raise HTTPException(
            503,
            f"{jobs.result_readers} results being read; retry later",
            headers={"Retry-After": "5"},
        )
    return StreamingResponse(
        _streamed(jobs, job_id, size, head, tail), media_type="application/json"
    )


async def _streamed(
    jobs: Jobs, job_id: str, size: int, head: bytes, tail: bytes
) -> AsyncIterator[bytes]:
    """The job's JSON with its result inflated on the way, slice by slice, as the client
    reads (the server's send waits on the connection): a reader holds RESULT_SLICE stored
    bytes and what they inflate to, never the whole result (TANDEM_RESULT_READERS at once)."""
    jobs.result_readers += 1
    try:
        yield head
        inflater = zlib.decompressobj()
        for start in range(0, size, RESULT_SLICE):
            piece = await asyncio.to_thread(jobs.store.result_slice, job_id, start, RESULT_SLICE)
            while piece:
                yield inflater.decompress(piece, RESULT_SLICE * 4)
                piece = inflater.unconsumed_tail
        yield inflater.flush() + tail
    finally:
        jobs.result_readers -= 1


@router.delete(
    "/jobs/{job_id}",
    operation_id="cancelJob",
    response_model=JobProgress,
    responses=problem_responses(404, 503),
)
async def cancel_job(request: Request, job_id: str = JOB_ID) -> Response:
    """Cancel a job: a queued one at once, a running one within a second (its worker is
    stopped). A finished job is left as it is. Answers the job's state."""
    state = await asyncio.to_thread(_jobs(request).store.cancel, job_id, caller(request))
    if state is None:
        raise _missing(job_id)
    return Response(_progress(state).model_dump_json(), media_type="application/json")


@router.get(
    "/jobs",
    operation_id="listJobs",
    response_model=JobList,
    responses=problem_responses(422, 503),
)
async def list_jobs(
    request: Request,
    cursor: str | None = Query(
        None,
        pattern=CURSOR,
        description="Where the previous page ended: its `next_cursor`. Absent: the newest jobs.",
        openapi_examples={
            "the next page": {
                "summary": "A next_cursor",
                "value": "1798150591.1967618_adbed87f7f734c5686153e2ac191a997",
            }
        },
    ),
    limit: int = Query(
        20,
        ge=1,
        le=LIST_PAGE,
        description="Jobs on this page at most.",
        openapi_examples={"a short page": {"summary": "Five jobs", "value": 5}},
    ),
) -> Response:
    """The caller's jobs (an admin key's: everyone's), newest first, a page at a time: each
    job's state without its request and result; `next_cursor` asks for the next page."""
    store = _jobs(request).store
    after = None if cursor is None else read_cursor(cursor)
    states, next_cursor = await asyncio.to_thread(store.listed, caller(request), after, limit)
    page = JobList(jobs=[_progress(state) for state in states], next_cursor=next_cursor)
    return Response(page.model_dump_json(), media_type="application/json")


async def _followed(request: Request, job_id: str = JOB_ID) -> AsyncIterator[JobState]:
    """The job an event stream follows (404 before the stream starts), within the caps on
    streams per process and per key: the place is taken here, before the stream, and given
    back after."""
    jobs, key = _jobs(request), caller(request).key_id
    per_key = request.app.state.settings.streams_per_key
    if jobs.streams >= MAX_STREAMS:
        raise HTTPException(
            503, f"{jobs.streams} event streams open; retry later", headers={"Retry-After": "5"}
        )
    if jobs.key_streams[key] >= per_key:
        raise HTTPException(
            429,
            f"this key has {jobs.key_streams[key]} event streams open here; its quota is "
            f"{per_key} (TANDEM_STREAMS_PER_KEY): close one, or retry later",
            headers={"Retry-After": "5"},
        )
    jobs.streams += 1
    jobs.key_streams[key] += 1
    JOB_STREAMS.inc()
    try:
        yield await _state(request, job_id)
    finally:
        jobs.streams -= 1
        jobs.key_streams[key] -= 1
        JOB_STREAMS.dec()


async def _follow(
    watch: JobWatch, first: JobState, after: int = 0
) -> AsyncIterator[ServerSentEvent]:
    """Each recorded event of the job numbered above after, in order (its id: its number);
    the job's state every EVENT_PERIOD s while none comes (without an id: a reconnecting
    client's Last-Event-ID names the last recorded event); then done. The job's poller
    (service.jobs.watch) reads the store for every stream of the job."""
    job_id, last_sent = first.id, None
    async with watch.follow(job_id, after) as (looks, read_before):
        events = await watch.backlog(job_id, after, read_before)
        look = await looks.get()  # the poller's next read: a state no older than the backlog
        if look.state is None:
            return
        state, events, complete = look.state, events + look.events, look.complete
        while True:
            for recorded in events:
                if recorded.number <= after:  # read both as backlog and by the poller
                    continue
                after = recorded.number
                data = _recorded(state, recorded).model_dump(mode="json")
                yield ServerSentEvent(event="progress", id=str(after), data=data)
            if events:
                last_sent = time.monotonic()
            elif last_sent is None or time.monotonic() - last_sent >= EVENT_PERIOD:
                last_sent = time.monotonic()
                data = _progress(state).model_dump(mode="json")
                yield ServerSentEvent(event="progress", data=data)
            if complete and state.done:  # every event of the final state is sent
                problem = json.loads(state.problem) if state.problem else None
                yield ServerSentEvent(
                    event="done", data={"id": job_id, "status": state.status, "problem": problem}
                )
                return
            if SHUTTING_DOWN.is_set():  # the client reconnects to another (or the next) process
                yield ServerSentEvent(event="closing", retry=1000, data={"id": job_id})
                return
            try:
                look = await asyncio.wait_for(looks.get(), EVENT_PERIOD)
            except TimeoutError:
                events = []
                continue
            if look.state is None:  # pruned meanwhile: a reconnection is told 404
                return
            state, events, complete = look.state, look.events, look.complete


def _last_event_id(request: Request) -> int:
    """The number of the last event a reconnecting client saw (0: none, or not a number)."""
    last = request.headers.get("last-event-id", "")
    return int(last) if last.isascii() and last.isdigit() and len(last) < 19 else 0


@router.get(
    "/jobs/{job_id}/events",
    operation_id="jobEvents",
    response_class=EventSourceResponse,
    responses={
        200: {"description": "progress events, then one done event"},
        **problem_responses(404, 429, 503),
    },
)
async def job_events(
    request: Request, first: JobState = Depends(_followed)
) -> AsyncIterator[ServerSentEvent]:
    """Server-Sent Events: a `progress` event (the job's state) on each change of task or
    stage, none skipped, and every second meanwhile; then one `done` event with the final
    status. A reconnecting client (Last-Event-ID) gets the events after the last it saw."""
    async for event in _follow(_jobs(request).watch, first, _last_event_id(request)):
        yield event
