"""A sweep: one plan request, some of its fields varied over values, planned in each mode
(tandem-sweep; service/sweep)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, model_validator

from .geometry import Integer, Strict

MAX_AXIS_VALUES = 10_000


class Axis(Strict):
    """One varied field: its path in the request and the values it takes."""

    path: str = Field(
        min_length=1,
        max_length=300,
        description="Dot-separated path into the request: object keys, list indices "
        "(workcell.robots.1.base.position.x) or a robot's name in place of its index "
        "(workcell.robots.right.base.position.x); an orientation's roll, pitch or yaw (rad, "
        "R = Rz(yaw) Ry(pitch) Rx(roll)) sets that angle and keeps the other two.",
    )
    values: list[Any] | None = Field(
        default=None,
        min_length=1,
        max_length=MAX_AXIS_VALUES,
        description="The values the field takes, any JSON (a start posture is a list).",
    )
    range: tuple[float, float, Integer] | None = Field(
        default=None,
        description="[lo, hi, n]: n evenly spaced values from lo to hi, both included.",
    )

    @model_validator(mode="after")
    def _one_of(self) -> Axis:
        if (self.values is None) == (self.range is None):
            raise ValueError("give either values or range")
        if self.range is not None and not 1 <= self.range[2] <= MAX_AXIS_VALUES:
            raise ValueError(f"range's n must be 1..{MAX_AXIS_VALUES}")
        return self


class SweepSpec(Strict):
    request: dict[str, Any] = Field(description="A plan request (the body of POST /v1/plan).")
    vary: list[Axis] = Field(
        min_length=1, max_length=8, description="The varied fields; their product is planned."
    )
    modes: list[Literal["pinv", "hqp"]] | None = Field(
        default=None,
        min_length=1,
        max_length=2,
        description="The modes each variant is planned in; default the request's mode.",
    )
