"""Stored jobs (API.md, "Long work: jobs")."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any, Literal

from pydantic import BaseModel, Field, computed_field

from .plan import Trajectory
from .problem import Problem

JobStatus = Literal["queued", "running", "succeeded", "failed", "cancelled"]
JobStage = Literal["queued", "planning", "timing", "done"]
_AS_RFC3339 = "`{}` as an RFC 3339 UTC time (e.g. '2026-12-22T13:45:07.123456Z'); null with it."


class JobCreated(BaseModel):
    id: str = Field(description="The job's id (32 hex digits); its URL is /v1/jobs/{id}.")
    status: JobStatus = Field(description="Always 'queued' on creation.")


class JobProgress(BaseModel):
    """A job's state without its request and result: GET's head, and each progress event."""

    id: str = Field(description="The job's id (32 hex digits).")
    status: JobStatus = Field(
        description="queued, running, then succeeded (the trajectory's status is 'succeeded'), "
        "failed (a failed trajectory, or a problem) or cancelled."
    )
    stage: JobStage = Field(description="What a running job is doing: planning, then timing.")
    progress: float = Field(
        ge=0.0,
        le=1.0,
        description="Fraction done, 0..1: planning takes 0.9 of it, by tasks done; 1 once "
        "succeeded.",
    )
    tasks_done: int = Field(ge=0, description="Tasks of the request planned so far.")
    task_count: int = Field(ge=0, description="Tasks in the request (0 until planning starts).")
    steps: int = Field(ge=0, description="Integration steps taken so far.")
    created: float = Field(description="When the job was queued, Unix time, s.")
    started: float | None = Field(description="When planning started, Unix time, s.")
    finished: float | None = Field(description="When the job ended, Unix time, s.")

    @computed_field(description=_AS_RFC3339.format("created"))  # type: ignore[prop-decorator]
    @property
    def created_at(self) -> str:
        return rfc3339(self.created)

    @computed_field(description=_AS_RFC3339.format("started"))  # type: ignore[prop-decorator]
    @property
    def started_at(self) -> str | None:
        return None if self.started is None else rfc3339(self.started)

    @computed_field(description=_AS_RFC3339.format("finished"))  # type: ignore[prop-decorator]
    @property
    def finished_at(self) -> str | None:
        return None if self.finished is None else rfc3339(self.finished)


def rfc3339(unix_time: float) -> str:
    """'2026-12-22T13:45:07.123456Z': UTC, microseconds, as RFC 3339 writes it."""
    return (
        datetime.fromtimestamp(unix_time, UTC)
        .isoformat(timespec="microseconds")
        .replace("+00:00", "Z")
    )


class Job(JobProgress):
    result: Trajectory | None = Field(
        description="The trajectory, once planned (also when its status is 'failed': it "
        "carries the reason); null before, and when the job ended with a problem."
    )
    problem: Problem | None = Field(
        description="Why the job ended without a trajectory (the problem /v1/plan would "
        "answer: 422, 504, ...); null otherwise."
    )
    request: dict[str, Any] | None = Field(
        default=None,
        description="The plan request the job was created with (the viewer draws its "
        "workcell); only with ?request=true.",
    )


class JobList(BaseModel):
    """A page of the caller's jobs, newest first."""

    jobs: list[JobProgress] = Field(description="The jobs on this page, newest first.")
    next_cursor: str | None = Field(
        description="Give it as `cursor` for the next page; null on the last page."
    )
