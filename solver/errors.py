"""Errors the solver raises for input it cannot use (mapped to 422 by the service)."""

from __future__ import annotations


class InvalidInput(ValueError):
    """Input that passed schema validation but cannot be built into a model.

    `loc` is the path of the offending field from the request body's root, as in
    pydantic's errors, so the service can name it.
    """

    def __init__(self, loc: tuple[str | int, ...], msg: str):
        super().__init__(f"{'.'.join(map(str, loc))}: {msg}")
        self.loc = tuple(loc)
        self.msg = msg

    def __reduce__(self):  # picklable: it crosses from a worker process to the server
        return InvalidInput, (self.loc, self.msg)

    def under(self, *prefix: str | int) -> InvalidInput:
        """The same error, its location prefixed (a caller knows where its input sits)."""
        return InvalidInput(tuple(prefix) + self.loc, self.msg)


class InfeasibleStep(RuntimeError):
    """No joint velocity satisfies the step's hard constraints (or the solver found none)."""


class DeadlineExceeded(RuntimeError):
    """The request's time budget ran out; the work stopped where it was."""


class Deadline:
    """A monotonic-clock budget the long loops check (cheaply) as they go."""

    def __init__(self, seconds: float | None):
        import time

        self._clock = time.monotonic
        self.expires = None if seconds is None else self._clock() + seconds
        self.seconds = seconds

    @classmethod
    def until(cls, expires: float | None, seconds: float | None) -> Deadline:
        """The budget that ends at `expires` (time.monotonic(), which every process shares)."""
        deadline = cls(None)
        deadline.expires, deadline.seconds = expires, seconds
        return deadline

    def check(self) -> None:
        if self.expires is not None and self._clock() > self.expires:
            raise DeadlineExceeded(f"the {self.seconds:g} s deadline was exceeded")


NO_DEADLINE = Deadline(None)


class Failure:
    """Why a plan failed, as a record (turned into text only at the wire). `kind` is one of
    API.md's: start_collision, start_limits, unreachable, stalled, tracking, joint_limits,
    collision, infeasible, timing, numerical, step_limit. `task` indexes the request's tasks
    (-1: the recovery motion; None: before any); `time` is where the returned trajectory stops
    because of it (set after timing); `cause`, an unreachable goal's reason: reach, singular,
    joint_limits or clearance (None: none found)."""

    __slots__ = ("kind", "task", "time", "detail", "cause")

    def __init__(
        self,
        kind: str,
        task: int | None,
        detail: str,
        time: float | None = None,
        cause: str | None = None,
    ):
        self.kind, self.task, self.detail, self.time, self.cause = kind, task, detail, time, cause

    def __repr__(self) -> str:
        return (
            f"Failure({self.kind!r}, {self.task!r}, {self.detail!r}, {self.time!r}, {self.cause!r})"
        )
