"""Stored jobs (API.md, "Long work: jobs")."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, Field

from .plan import Trajectory
from .problem import Problem

JobStatus = Literal["queued", "running", "succeeded", "failed", "cancelled"]
JobStage = Literal["queued", "planning", "timing", "done"]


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
