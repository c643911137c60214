"""Service settings from environment variables (TANDEM_*), with defaults."""

from __future__ import annotations

import os
from dataclasses import dataclass

from solver.urdf import URDFLimits


def _env(name: str, default, cast):
    raw = os.environ.get(f"TANDEM_{name}")
    return default if raw in (None, "") else cast(raw)


@dataclass(frozen=True)
class Settings:
    host: str = "127.0.0.1"
    port: int = 8000
    workers: int = 1  # uvicorn worker processes
    plan_threads: int = 1  # planning threads per worker process
    queue_size: int = 8  # requests waiting for a planning thread, beyond those running
    deadline: float = 30.0  # s per planning request (504 past it)
    max_body_bytes: int = 8 * 1024 * 1024
    max_steps: int = 60_000  # integration steps a plan may take
    max_path_length: float = 20.0  # m of relative path per move task
    urdf_max_bytes: int = URDFLimits.max_bytes  # per URDF description (solver.urdf)
    urdf_max_links: int = URDFLimits.max_links
    urdf_max_joints: int = URDFLimits.max_joints
    urdf_max_depth: int = URDFLimits.max_depth  # joints from the root to the deepest link
    log_level: str = "info"

    def urdf_limits(self) -> URDFLimits:
        return URDFLimits(max_bytes=self.urdf_max_bytes, max_links=self.urdf_max_links,
                          max_joints=self.urdf_max_joints, max_depth=self.urdf_max_depth)

    @classmethod
    def from_env(cls) -> "Settings":
        return cls(
            host=_env("HOST", cls.host, str),
            port=_env("PORT", cls.port, int),
            workers=_env("WORKERS", cls.workers, int),
            plan_threads=_env("PLAN_THREADS", cls.plan_threads, int),
            queue_size=_env("QUEUE_SIZE", cls.queue_size, int),
            deadline=_env("DEADLINE", cls.deadline, float),
            max_body_bytes=_env("MAX_BODY_BYTES", cls.max_body_bytes, int),
            max_steps=_env("MAX_STEPS", cls.max_steps, int),
            max_path_length=_env("MAX_PATH_LENGTH", cls.max_path_length, float),
            urdf_max_bytes=_env("URDF_MAX_BYTES", cls.urdf_max_bytes, int),
            urdf_max_links=_env("URDF_MAX_LINKS", cls.urdf_max_links, int),
            urdf_max_joints=_env("URDF_MAX_JOINTS", cls.urdf_max_joints, int),
            urdf_max_depth=_env("URDF_MAX_DEPTH", cls.urdf_max_depth, int),
            log_level=_env("LOG_LEVEL", cls.log_level, str),
        )
