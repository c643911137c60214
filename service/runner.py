"""CPU work out of the server process: bounded pools of worker processes, bytes in and bytes
out, with a per-request deadline that holds even when the work does not check it.

The event loop shares one GIL with whatever runs in its process. Validating a 3 MB body is a
handful of C calls of tens of milliseconds each, and any one of them held `/healthz` back
(76-125 ms worst measured with four such bodies on threads). In worker processes nothing but
bytes crosses to the server: the body goes out as the raw request bytes, the answer comes back
as serialised JSON, and the loop only ever copies them.

Each pool thread owns one worker process and hands it one job at a time. The thread waits on
the pipe, GIL released, for at most the job's remaining budget plus `GRACE`: the solver's
loops check the deadline and answer 504 themselves long before that, and a worker that still
has not answered (a C call that never returns) is killed and replaced. A worker that dies
(a crash in a C library) is replaced too; the server stays up.

The app keeps one pool per kind of work, so one kind cannot starve another: plans, kinematics,
and the checks that answer bad bodies before the planning queue."""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from solver.errors import DeadlineExceeded

from . import worker
from .forkserver import CONTEXT
from .observability import WORK_IN_FLIGHT

GRACE = 0.5  # s past a job's deadline before its worker is killed
HEARTBEAT = 1.0  # s between two calls of a job's message callback when the worker is silent
START_TIMEOUT = 120.0  # s a new worker may take to import and warm up


class QueueFull(RuntimeError):
    pass


class NotReady(RuntimeError):
    """The pool's workers are still starting (503 not-ready: a start on a busy machine is
    slow, never fatal)."""


class WorkerStopped(RuntimeError):
    """The worker process died during the job (it was replaced)."""


class Cancelled(RuntimeError):
    """The job's message callback asked to stop it: its worker was replaced."""


# (payload | None) -> stop?: called with each message a job sends on the way, and with None
# every HEARTBEAT s of silence.
MessageCallback = Callable[[Any], bool]


class Worker:
    """One worker process (forked from the fork server: no state shared with the server) and
    its pipe."""

    def __init__(self, warm: str, log_level: str):
        self.warm, self.log_level = warm, log_level
        self._start()

    def _start(self) -> None:
        context = CONTEXT
        self.connection, child = context.Pipe()
        self.process = context.Process(
            target=worker.serve,
            args=(child, self.warm, self.log_level),
            daemon=True,
            name=f"tandem-{self.warm}",
        )
        self.process.start()
        child.close()
        self.ready = False

    def wait_ready(self, timeout: float) -> None:
        if not self.ready:
            self._receive(timeout)
            self.ready = True

    def _receive(self, timeout: float | None) -> Any:
        if not self.connection.poll(timeout):
            raise TimeoutError
        try:
            return self.connection.recv()
        except (EOFError, OSError):
            raise WorkerStopped(f"the worker process stopped (exit code {self._reap()})") from None

    def _reap(self) -> int | None:
        self.process.join(timeout=5)
        return self.process.exitcode

    def replace(self) -> None:
        self.process.kill()
        self._reap()
        self.connection.close()
        self._start()

    def call(
        self,
        job: str,
        expires: float | None,
        seconds: float | None,
        arguments: tuple,
        on_message: MessageCallback | None = None,
    ) -> Any:
        """job(deadline, *arguments) in the process; its exception re-raised here."""
        if not self.process.is_alive():  # it died between jobs: this job goes to its replacement
            self.replace()
        try:
            self.wait_ready(
                START_TIMEOUT if expires is None else max(expires - time.monotonic(), 0.0) + GRACE
            )
            try:
                self.connection.send((job, expires, seconds, arguments))
            except OSError:
                raise WorkerStopped(
                    f"the worker process stopped (exit code {self._reap()})"
                ) from None
            outcome, value = self._reply(expires, on_message)
        except TimeoutError:
            self.replace()
            raise DeadlineExceeded(f"the {seconds:g} s deadline was exceeded") from None
        except (WorkerStopped, Cancelled):
            self.replace()
            raise
        if outcome == "error":
            error, remote_traceback = value
            raise error from worker.RemoteTraceback(remote_traceback)
        return value

    def _reply(self, expires: float | None, on_message: MessageCallback | None) -> Any:
        """The job's answer; its messages on the way go to on_message."""
        while True:
            remaining = None if expires is None else max(expires - time.monotonic(), 0.0) + GRACE
            if on_message is None:
                return self._receive(remaining)
            wait = HEARTBEAT if remaining is None else min(remaining, HEARTBEAT)
            try:
                message = self._receive(wait)
            except TimeoutError:
                if remaining is not None and remaining <= wait:
                    raise
                message = None
            if message is not None and message[0] != "progress":
                return message
            if on_message(None if message is None else message[1]):
                raise Cancelled("cancelled")

    def stop(self) -> None:
        self.connection.close()  # the worker's next read ends its loop
        self.process.join(timeout=2)
        if self.process.is_alive():
            self.process.kill()


class Place:
    """A place taken in a pool (WorkPool.take_place), given back once: by the work's end once
    handed over to run(), else by abandon()."""

    def __init__(self, pool: WorkPool):
        self.pool, self.held, self.handed_over = pool, True, False

    def release(self) -> None:
        if self.held:
            self.held = False
            self.pool._give_back()

    def abandon(self) -> None:
        """The request ended without running its work (refused, failed its check)."""
        if not self.handed_over:
            self.release()


class WorkPool:
    def __init__(
        self,
        processes: int,
        queue_size: int,
        deadline: float | None,
        name: str,
        warm: str,
        log_level: str = "info",
        eager: bool = True,
    ):
        """eager: every worker starts now (the service is ready once they are warm); else
        each starts at its pool's first request (forked warm: well under a second), and the
        pool holds no process until then."""
        self.name = name
        self.deadline = deadline
        self.places = processes + queue_size  # requests running or queued at most
        self._taken = 0  # places taken: by requests running or queued, or about to be
        self._in_flight_gauge = WORK_IN_FLIGHT.labels(name)
        self._lock = threading.Lock()
        self._local = threading.local()
        self._workers: list[Worker] = []

        self._closing = False

        def own_worker() -> None:
            try:
                self._local.worker = Worker(warm, log_level)
            except (EOFError, OSError):
                if self._closing:  # shut down while starting: the fork server is gone
                    return
                raise
            with self._lock:
                self._workers.append(self._local.worker)

        self.pool = ThreadPoolExecutor(
            max_workers=processes, thread_name_prefix=name, initializer=own_worker
        )
        # Every thread and its process started now, warming up in parallel (wait_ready): the
        # barrier puts each start on a thread of its own. No time limit: on a busy machine a
        # start takes longer, and the pool answers NotReady meanwhile.
        self._started = started = threading.Barrier(processes)
        self._ready = [
            self.pool.submit(lambda: (started.wait(), self._local.worker.wait_ready(None)))
            for _ in range(processes if eager else 0)
        ]
        self._warm = not eager  # a lazy pool's first request waits for its worker itself

    def wait_ready(self) -> None:
        """Return once every worker has warmed up, however long it takes (or raise what
        stopped one)."""
        for future in self._ready:
            future.result()
        self._warm = True

    @property
    def in_flight(self) -> int:
        """Places taken: requests running or queued, or about to be."""
        return self._taken

    def refuse_if_full(self) -> None:
        """NotReady or QueueFull now, where run() would raise it."""
        if not self._warm:
            raise NotReady(f"the {self.name} workers are still starting")
        if self._taken >= self.places:
            raise QueueFull(f"{self._taken} {self.name} requests already running or queued")

    def take_place(self) -> Place:
        """A place for a request whose work comes later (its body still unread): NotReady or
        QueueFull now if there is none. A request refused then costs nothing more, and no
        more requests than places ever get past this."""
        with self._lock:
            self.refuse_if_full()
            self._taken += 1
        return Place(self)

    def _give_back(self) -> None:
        with self._lock:
            self._taken -= 1

    async def run(
        self,
        job: str,
        *arguments,
        on_message: MessageCallback | None = None,
        place: Place | None = None,
    ) -> Any:
        """service.work's <job>(deadline, *arguments) in a worker, in the place given or a
        new one (NotReady before the workers have started, QueueFull when the pool is full);
        DeadlineExceeded when the budget (queueing included) runs out."""
        place = place or self.take_place()
        place.handed_over = True  # released when the work ends, not when its request does
        self._in_flight_gauge.inc()
        expires = None if self.deadline is None else time.monotonic() + self.deadline

        def done(_future) -> None:
            self._in_flight_gauge.dec()
            place.release()

        def work() -> Any:
            worker, budget_ends = self._local.worker, expires
            if not worker.ready:  # starting (a lazy pool's first, or a replacement): the
                waited = time.monotonic()  # service's time, not the request's
                worker.wait_ready(START_TIMEOUT)
                if budget_ends is not None:
                    budget_ends += time.monotonic() - waited
            return worker.call(job, budget_ends, self.deadline, arguments, on_message)

        try:
            future = self.pool.submit(work)
        except BaseException:
            done(None)
            raise
        future.add_done_callback(done)
        return await asyncio.wrap_future(future)

    def shutdown(self) -> None:
        self._closing = True
        self._started.abort()  # threads still waiting for the others to start: released
        self.pool.shutdown(wait=False, cancel_futures=True)
        for each in self._workers:
            each.stop()
