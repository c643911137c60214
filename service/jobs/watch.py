"""One poller per followed job in each server process, fanning out to every event stream
that follows it: N streams of one job cost one read of the store per poll, not N. On
PostgreSQL the store's announcements (LISTEN/NOTIFY) wake a job's poller at once, and the
poll is only the fallback."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass, field

from ..observability import JOB_POLLERS
from .store import EVENTS_PAGE, JobEvent, JobState, JobStore

POLL = 0.1  # s between two reads of a followed job when nothing announces its changes
ANNOUNCED_POLL = 1.0  # s between two reads when the store announces them (PostgreSQL)


@dataclass
class Look:
    """What one read of the store found: the job's state (None: gone) and its events after
    the previous read's."""

    state: JobState | None
    events: list[JobEvent]
    complete: bool  # every event of this state is among those read so far


@dataclass
class _Poller:
    job_id: str
    after: int
    followers: set[asyncio.Queue] = field(default_factory=set)
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    task: asyncio.Task | None = None


def _look(store: JobStore, job_id: str, after: int) -> Look:
    """The job's state, then its events after the number given (in this order: every event
    of that state is among them once the page is not full)."""
    state = store.state(job_id)
    events = store.events(job_id, after)
    return Look(state, events, len(events) < EVENTS_PAGE)


class JobWatch:
    def __init__(self, store: JobStore):
        self.store = store
        self.poll = ANNOUNCED_POLL if store.postgresql else POLL
        self._pollers: dict[str, _Poller] = {}

    def changed(self, job_id: str) -> None:
        """The store announced a change of the job (on the event loop)."""
        poller = self._pollers.get(job_id)
        if poller is not None:
            poller.wake.set()

    @asynccontextmanager
    async def follow(self, job_id: str, after: int) -> AsyncIterator[tuple[asyncio.Queue, int]]:
        """A queue of the job's Looks from its poller (started for the first follower,
        stopped after the last), and the number of the last event the poller had read
        before: the follower reads those itself (backlog)."""
        poller = self._pollers.get(job_id)
        if poller is None or poller.task is None or poller.task.done():
            poller = self._pollers[job_id] = _Poller(job_id, after)
            poller.task = asyncio.create_task(self._run(poller))
            JOB_POLLERS.inc()
            poller.task.add_done_callback(lambda _: JOB_POLLERS.dec())
        else:
            poller.wake.set()  # its next read now: the new follower's first look
        queue: asyncio.Queue = asyncio.Queue()
        poller.followers.add(queue)
        try:
            yield queue, poller.after
        finally:
            poller.followers.discard(queue)
            if not poller.followers and self._pollers.get(job_id) is poller:
                del self._pollers[job_id]
                if poller.task is not None:
                    poller.task.cancel()

    async def backlog(self, job_id: str, after: int, until: int) -> list[JobEvent]:
        """The job's events numbered above after up to until (what its poller read before
        this follower came)."""
        events: list[JobEvent] = []
        while after < until:
            page = await asyncio.to_thread(self.store.events, job_id, after)
            events += [event for event in page if event.number <= until]
            if len(page) < EVENTS_PAGE:
                break
            after = page[-1].number
        return events

    async def _run(self, poller: _Poller) -> None:
        while poller.followers:
            poller.wake.clear()
            look = await asyncio.to_thread(_look, self.store, poller.job_id, poller.after)
            if look.events:
                poller.after = look.events[-1].number
            for queue in poller.followers:
                queue.put_nowait(look)
            if look.complete and (look.state is None or look.state.done):
                return
            if look.complete:
                try:
                    await asyncio.wait_for(poller.wake.wait(), self.poll)
                except TimeoutError:
                    pass
