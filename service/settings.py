"""Service settings from environment variables (TANDEM_*), validated at start-up: a bad value
stops the process with a message naming the variable, instead of failing later."""

from __future__ import annotations

import os
import re
from typing import Annotated, Literal

from pydantic import Field, ValidationError, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from solver.request_limits import PlanLimits
from solver.urdf import URDFLimits

from .jobs.database import store_url
from .jobs.store import StoreLimits


def _state_home() -> str:
    """$XDG_STATE_HOME, else ~/.local/state."""
    return os.environ.get("XDG_STATE_HOME") or os.path.expanduser("~/.local/state")


KEY_HASH = re.compile(r"sha256:([0-9a-f]{64})")


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="TANDEM_", frozen=True, extra="forbid")

    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=1, le=65535)
    workers: int = Field(default=1, ge=1, description="uvicorn worker processes")
    plan_threads: int = Field(
        default=1, ge=1, description="planning worker processes per server process"
    )
    long_plan_steps: int = Field(
        default=8000,
        ge=1,
        description="integration steps (the admission's estimate) above which a plan is long: "
        "it goes to the long plans' workers, never ahead of or behind the short ones",
    )
    long_plan_threads: int = Field(
        default=1, ge=1, description="worker processes for long plans per server process"
    )
    long_queue_size: int = Field(
        default=2, ge=0, description="long plan requests waiting for a long plans' worker"
    )
    queue_size: int = Field(
        default=8, ge=0, description="plan requests waiting for a planning thread"
    )
    kinematics_threads: int = Field(
        default=1, ge=1, description="worker processes for /v1/kinematics (not behind plans)"
    )
    parse_threads: int = Field(
        default=1,
        ge=1,
        description="worker processes that validate plan bodies and answer "
        "the refusals that need no planning, before the planning queue",
    )
    deadline: float = Field(default=30.0, gt=0, description="s per planning request (504 past it)")
    max_body_bytes: int = Field(default=8 * 1024 * 1024, ge=1)
    body_timeout: float = Field(
        default=10.0, gt=0, description="s a client has to send a request's body (408 past it)"
    )
    header_timeout: float = Field(
        default=10.0, gt=0, description="s a client has to send a request's headers"
    )
    keep_alive_timeout: float = Field(
        default=5.0, gt=0, description="s an idle keep-alive connection stays open"
    )
    max_steps: int = Field(default=60_000, ge=1, description="integration steps a plan may take")
    max_path_length: float = Field(
        default=20.0, gt=0, description="m of relative path per move task"
    )
    max_step_joints: int = Field(
        default=1_000_000, ge=1, description="integration steps x joints a plan may take"
    )
    max_points: int = Field(
        default=100_000, ge=2, description="samples a timed trajectory may have"
    )
    urdf_max_bytes: int = Field(
        default=URDFLimits.max_bytes, ge=1, description="UTF-8 bytes of one URDF description"
    )
    urdf_max_links: int = Field(default=URDFLimits.max_links, ge=1, description="links in one URDF")
    urdf_max_joints: int = Field(
        default=URDFLimits.max_joints, ge=1, description="joints in one URDF"
    )
    urdf_max_depth: int = Field(
        default=URDFLimits.max_depth,
        ge=1,
        description="joints from a URDF's root to its deepest link",
    )
    jobs_db: str = Field(
        default_factory=lambda: _state_home() + "/tandem/jobs.sqlite",
        description="the stored jobs' store: a SQLite file (':memory:': kept in the process "
        "only), or a SQLAlchemy URL, sqlite:///<file> or postgresql+psycopg://<user>:"
        "<password>@<host>/<database> (shared by replicas)",
    )
    job_workers: int = Field(
        default=1, ge=0, description="worker processes that plan stored jobs (0: no jobs)"
    )
    job_deadline: float = Field(default=600.0, gt=0, description="s one stored job may plan")
    jobs_max: int = Field(
        default=1000, ge=1, description="jobs stored at most (the oldest finished ones go first)"
    )
    jobs_max_age: float = Field(
        default=7 * 24 * 3600.0, gt=0, description="s a finished job is kept"
    )
    jobs_max_bytes: int = Field(
        default=1 << 30,
        ge=1,
        description="bytes the stored jobs hold at most, compressed requests and results "
        "(the oldest finished ones go first)",
    )
    jobs_per_key: int = Field(
        default=100, ge=1, description="jobs one key may have queued or running at once"
    )
    jobs_bytes_per_key: int = Field(
        default=256 << 20,
        ge=1,
        description="bytes one key's stored jobs hold at most (its oldest finished ones go first)",
    )
    result_readers: int = Field(
        default=64,
        ge=1,
        description="job results streamed at once per server process (about 1 MB each); "
        "beyond, 503",
    )
    streams_per_key: int = Field(
        default=8, ge=1, description="job event streams one key may hold open per process"
    )
    test_step_pause: float = Field(
        default=0.0,
        ge=0.0,
        le=0.1,
        description="tests only: s the planner sleeps after each integration step, so that a "
        "plan lasts by its size on any machine (0: off)",
    )
    log_level: Literal["critical", "error", "warning", "info", "debug"] = "info"
    api_keys: Annotated[tuple[str, ...], NoDecode] = Field(
        default=(),
        description="sha256:<hex of a key's SHA-256>, comma-separated; empty: no authentication",
    )
    admin_keys: Annotated[tuple[str, ...], NoDecode] = Field(
        default=(),
        description="keys (as api_keys writes them) that also see and cancel every key's jobs",
    )
    cors_origins: Annotated[tuple[str, ...], NoDecode] = Field(
        default=(),
        description="origins allowed to call from a browser, comma-separated; empty: none",
    )

    @field_validator("log_level", mode="before")
    @classmethod
    def _lower_case(cls, value):
        return value.lower() if isinstance(value, str) else value

    @field_validator("api_keys", "admin_keys", "cors_origins", mode="before")
    @classmethod
    def _comma_separated(cls, value):
        if isinstance(value, str):
            return tuple(item.strip() for item in value.split(",") if item.strip())
        return value

    @field_validator("api_keys", "admin_keys")
    @classmethod
    def _key_hashes(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        for item in value:
            if not KEY_HASH.fullmatch(item.lower()):
                raise ValueError(
                    "each key is sha256:<64 hex digits> (the SHA-256 of the key, never the key "
                    "itself)"
                )
        return tuple(item.lower() for item in value)

    @field_validator("jobs_db")
    @classmethod
    def _store(cls, value: str) -> str:
        store_url(value)  # ValueError: what the store can be
        return value

    @property
    def api_key_digests(self) -> tuple[bytes, ...]:
        """Every key's digest, the admin keys' too (they are keys as well)."""
        keys = dict.fromkeys((*self.api_keys, *self.admin_keys))
        return tuple(bytes.fromhex(item.removeprefix("sha256:")) for item in keys)

    @property
    def admin_key_digests(self) -> frozenset[bytes]:
        return frozenset(bytes.fromhex(item.removeprefix("sha256:")) for item in self.admin_keys)

    def store_limits(self) -> StoreLimits:
        return StoreLimits(
            max_jobs=self.jobs_max,
            max_age=self.jobs_max_age,
            max_bytes=self.jobs_max_bytes,
            key_jobs=self.jobs_per_key,
            key_bytes=self.jobs_bytes_per_key,
        )

    def urdf_limits(self) -> URDFLimits:
        return URDFLimits(
            max_bytes=self.urdf_max_bytes,
            max_links=self.urdf_max_links,
            max_joints=self.urdf_max_joints,
            max_depth=self.urdf_max_depth,
        )

    def plan_limits(self) -> PlanLimits:
        """What one plan request may ask for (TANDEM_MAX_STEPS, ...)."""
        return PlanLimits(
            max_steps=self.max_steps,
            max_path_length=self.max_path_length,
            max_step_joints=self.max_step_joints,
            max_points=self.max_points,
            urdf=self.urdf_limits(),
            step_pause=self.test_step_pause,
        )

    @classmethod
    def from_env(cls) -> Settings:
        """The settings, or SystemExit with one line per bad variable."""
        try:
            return cls()
        except ValidationError as error:
            lines = []
            for e in error.errors(include_url=False):
                name = "_".join(map(str, e["loc"])).upper()
                secret = name in ("API_KEYS", "ADMIN_KEYS", "JOBS_DB")  # keys, a URL's password
                shown = not secret and isinstance(e.get("input"), str)
                lines.append(
                    f"TANDEM_{name}: {e['msg']}" + (f" (got {e['input']!r})" if shown else "")
                )
            raise SystemExit("invalid settings:\n  " + "\n  ".join(lines)) from None
