"""CPU work off the event loop: bounded pools of threads with a per-request deadline. Every
long solver loop checks the deadline, so a request past it really stops and its thread is
free again; a full queue is refused at once (503) instead of piling up.

The app keeps one pool per kind of work, so one kind cannot starve another: plans, kinematics,
and the parsing / validation / serialisation of bodies."""

from __future__ import annotations

import asyncio
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, TypeVar

from solver.errors import Deadline

T = TypeVar("T")


class QueueFull(RuntimeError):
    pass


class WorkPool:
    def __init__(self, threads: int, queue_size: int, deadline: float | None, name: str = "plan"):
        self.name = name
        self.pool = ThreadPoolExecutor(max_workers=threads, thread_name_prefix=name)
        self.capacity = threading.BoundedSemaphore(threads + queue_size)
        self.deadline = deadline
        self.threads = threads
        self._in_flight = 0
        self._lock = threading.Lock()
        # Every thread started now: a thread started on demand waits for the GIL to say it is
        # up, and the event loop that submitted the work waits with it (tens of ms measured
        # while another thread validates a big body).
        started = threading.Barrier(threads + 1)
        for _ in range(threads):
            self.pool.submit(started.wait)
        started.wait(timeout=30)

    @property
    def in_flight(self) -> int:
        """Requests running or queued."""
        return self._in_flight

    async def run(self, work: Callable[[Deadline], T]) -> T:
        """work(deadline) in the pool; QueueFull when it is full, DeadlineExceeded (from the
        work itself) when the budget runs out."""
        if not self.capacity.acquire(blocking=False):
            raise QueueFull(f"{self._in_flight} {self.name} requests already running or queued")
        with self._lock:
            self._in_flight += 1
        deadline = Deadline(self.deadline)  # counts queueing time too

        def done(_future) -> None:
            with self._lock:
                self._in_flight -= 1
            self.capacity.release()

        future = self.pool.submit(work, deadline)
        future.add_done_callback(done)
        return await asyncio.wrap_future(future)

    def shutdown(self) -> None:
        self.pool.shutdown(wait=False, cancel_futures=True)


PlanRunner = WorkPool  # the planning pool's earlier name
