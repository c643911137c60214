"""The jobs' background runner, in each server process: as many slots as job worker
processes, each claiming the oldest queued job from the store, planning it in the jobs' own
pool (so stored jobs never wait behind, or hold up, /v1/plan) and writing its progress,
heartbeat and result back. A job cancelled while running has its worker replaced.

The runner outlives its store: an error of the store (locked past its busy timeout, full,
corrupt) is logged, and retried with a backoff, for as long as the process lives; meanwhile
`store_error` says why no job runs (/readyz answers 503 with it)."""

from __future__ import annotations

import asyncio
import logging
import time
from collections import Counter
from collections.abc import Callable

from sqlalchemy.exc import SQLAlchemyError

from schemas import Problem
from solver.request_limits import PlanLimits

from ..runner import Cancelled, WorkPool
from .store import JobStore, Report
from .watch import JobWatch

POLL = 1.0  # s between two looks at the queue when nobody says a job was queued
BACKOFF = (0.1, 5.0)  # s before the first retry of a failed store operation, and at most
STALE = 10.0  # s without a heartbeat before another process's running job is requeued
log = logging.getLogger("tandem.jobs")


class JobRunner:
    def __init__(
        self,
        store: JobStore,
        pool: WorkPool,
        limits: PlanLimits,
        slots: int,
        record: Callable[[tuple], None],
        problem_of: Callable[[BaseException], Problem],
    ):
        self.store, self.pool, self.limits, self.slots = store, pool, limits, slots
        self.record, self.problem_of = record, problem_of
        self._queued = asyncio.Event()
        self._tasks: list[asyncio.Task] = []
        self._last_sweep = 0.0
        self.store_error: str | None = None  # why jobs cannot run now (None: they can)

    def start(self) -> None:
        self._tasks = [asyncio.create_task(self._slot()) for _ in range(self.slots)]

    def queued(self) -> None:
        """A job was queued here: a free slot takes it now."""
        self._queued.set()

    async def stop(self) -> None:
        """Slots stopped; this process's running jobs go back to the queue (a restart plans
        them again: the same request gives the same trajectory)."""
        for task in self._tasks:
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        try:
            moved = await asyncio.to_thread(self.store.requeue)
        except (SQLAlchemyError, OSError) as error:  # another process requeues them (STALE)
            log.error("running jobs not requeued at shutdown: %s", error)
            return
        if moved:
            log.info("requeued %d running jobs at shutdown", moved)

    async def _stored(self, operation: Callable, *arguments):
        """A store operation, in a thread, retried with a growing pause until it succeeds."""
        pause = BACKOFF[0]
        while True:
            try:
                value = await asyncio.to_thread(operation, *arguments)
            except (SQLAlchemyError, OSError) as error:
                reason = f"the jobs' store: {type(error).__name__}: {str(error).splitlines()[0]}"
                if reason != self.store_error:
                    log.error("%s; retrying every %g s at most", reason, BACKOFF[1])
                self.store_error = reason
                await asyncio.sleep(pause)
                pause = min(2 * pause, BACKOFF[1])
                continue
            if self.store_error:
                log.info("the jobs' store answers again")
                self.store_error = None
            return value

    async def _slot(self) -> None:
        while True:
            await self._sweep()
            claimed = await self._stored(self.store.claim)
            if claimed is None:
                try:
                    await asyncio.wait_for(self._queued.wait(), POLL)
                except TimeoutError:
                    pass
                self._queued.clear()
                continue
            await self._run(claimed.id, claimed.request)

    async def _sweep(self) -> None:
        """Retention, and the running jobs of processes that died, at most every POLL s."""
        if time.monotonic() - self._last_sweep < POLL:
            return
        self._last_sweep = time.monotonic()
        await self._stored(self.store.prune)
        moved = await self._stored(self.store.requeue, STALE)
        if moved:
            log.info("requeued %d jobs whose process stopped", moved)

    async def _run(self, job_id: str, request: bytes) -> None:
        def on_message(payload) -> bool:  # on the pool's thread
            try:
                return self.store.report(job_id, None if payload is None else Report(*payload))
            except (SQLAlchemyError, OSError) as error:  # progress is lost, the plan goes on
                log.warning("job %s: its progress not stored: %s", job_id, error)
                return False

        try:
            result, status, records = await self.pool.run(
                "plan_job", request, self.limits, on_message=on_message
            )
        except Cancelled:
            await self._stored(self.store.finish, job_id, "cancelled")
            return
        except Exception as error:
            problem = self.problem_of(error)
            if problem.status == 500:
                log.error("job %s: %s", job_id, error, exc_info=error)
            problem_json = problem.model_dump_json(exclude_none=True)
            await self._stored(self.store.finish, job_id, "failed", None, problem_json)
            return
        for record in records:
            self.record(record)
        await self._stored(self.store.finish, job_id, status, result)


class Jobs:
    """What the jobs' routes use: the store, the runner, the jobs' pollers, and the count of
    open event streams (this process's, in all and per key)."""

    def __init__(self, store: JobStore, runner: JobRunner):
        self.store, self.runner, self.streams = store, runner, 0
        self.result_readers = 0  # results being streamed (GET /v1/jobs/{id})
        self.key_streams: Counter[str | None] = Counter()
        self.watch = JobWatch(store)
        self._stop_listening: Callable[[], None] | None = None

    def listen(self) -> None:
        """The store's announcements (PostgreSQL) wake the runner and the jobs' pollers, from
        the listening thread onto this event loop."""
        loop = asyncio.get_running_loop()

        def on_job(job_id: str) -> None:
            loop.call_soon_threadsafe(self.watch.changed, job_id)

        def on_queued() -> None:
            loop.call_soon_threadsafe(self.runner.queued)

        self._stop_listening = self.store.listen(on_job, on_queued)

    def stop_listening(self) -> None:
        if self._stop_listening is not None:
            self._stop_listening()
