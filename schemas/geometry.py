"""Geometric wire types: Point, Vector3, Quaternion (ROS order), Pose. Coordinates are held
within 1 km (schemas.bounds); directions and quaternions must be non-zero."""

from __future__ import annotations

import math
from typing import Annotated

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, model_validator
from pydantic import Strict as StrictType

from .bounds import MAX_DISTANCE


class Strict(BaseModel):
    """Base of every request model: unknown fields and non-finite numbers are rejected, and
    no value changes its JSON type (`false` is not 0.0, `0` is not false, "1" is not 1)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)


def _not_a_bool(value: object) -> object:
    if isinstance(value, bool):
        raise ValueError("Input should be a valid integer, not a boolean")
    return value


# A JSON integer: 3 or 3.0 (JSON Schema's "integer" is any number without a fraction), never
# true/false or "3".
Integer = Annotated[int, StrictType(False), BeforeValidator(_not_a_bool)]


Coordinate = Annotated[
    float, Field(ge=-MAX_DISTANCE, le=MAX_DISTANCE, description="m, within 1 km")
]


def _all_zero(*names: str, required: tuple[str, ...] = ()) -> dict:
    """JSON Schema for "these fields are all 0 (or absent)", to be ruled out with `not`."""
    schema: dict = {"properties": {name: {"const": 0} for name in names}}
    if required:
        schema["required"] = list(required)
    return schema


def _unit(values: tuple[float, ...]) -> tuple[float, ...] | None:
    """The values scaled to unit length, or None when they are all zero. Dividing by the
    largest magnitude first keeps subnormal input exact (then hypot cannot underflow)."""
    largest = max(abs(v) for v in values)
    if largest == 0.0:
        return None
    scaled = [v / largest for v in values]
    norm = math.hypot(*scaled)
    return tuple(v / norm for v in scaled)


class Vector3(Strict):
    x: Coordinate = Field(default=0.0, description="x component, m (within 1 km).")
    y: Coordinate = Field(default=0.0, description="y component, m (within 1 km).")
    z: Coordinate = Field(default=0.0, description="z component, m (within 1 km).")

    def as_list(self) -> list[float]:
        return [self.x, self.y, self.z]


class Point(Vector3):
    pass


class UnitVector3(Vector3):
    """A direction; must be non-zero and is normalised on input."""

    model_config = ConfigDict(json_schema_extra={"not": _all_zero("x", "y", "z")})

    x: Coordinate = Field(
        default=0.0, description="x component of the direction, unitless (normalised on input)."
    )
    y: Coordinate = Field(
        default=0.0, description="y component of the direction, unitless (normalised on input)."
    )
    z: Coordinate = Field(
        default=0.0, description="z component of the direction, unitless (normalised on input)."
    )

    @model_validator(mode="after")
    def _normalise(self) -> UnitVector3:
        unit = _unit((self.x, self.y, self.z))
        if unit is None:
            raise ValueError("direction must be a non-zero vector")
        self.x, self.y, self.z = unit
        return self


class Quaternion(Strict):
    """Orientation as a quaternion in ROS order; non-unit input is normalised (any non-zero
    scale works)."""

    model_config = ConfigDict(
        json_schema_extra={"not": _all_zero("x", "y", "z", "w", required=("w",))}
    )

    x: float = Field(default=0.0, description="x component of the vector part (unit quaternion).")
    y: float = Field(default=0.0, description="y component of the vector part (unit quaternion).")
    z: float = Field(default=0.0, description="z component of the vector part (unit quaternion).")
    w: float = Field(default=1.0, description="w, the scalar part (unit quaternion).")

    @model_validator(mode="after")
    def _normalise(self) -> Quaternion:
        unit = _unit((self.x, self.y, self.z, self.w))
        if unit is None:
            raise ValueError(
                "quaternion must be non-zero (it is normalised, so any non-zero scale works)"
            )
        self.x, self.y, self.z, self.w = unit
        return self


class Pose(Strict):
    position: Point = Field(
        default_factory=Point, description="Position of the frame's origin, m; default the origin."
    )
    orientation: Quaternion = Field(
        default_factory=Quaternion, description="Orientation of the frame; default identity."
    )


class PointOutput(BaseModel):
    """A computed position (a response): not held to the input bounds (a tool may reach past
    1 km)."""

    x: float = Field(description="x coordinate, m.")
    y: float = Field(description="y coordinate, m.")
    z: float = Field(description="z coordinate, m.")


class QuaternionOutput(BaseModel):
    """A computed unit quaternion, ROS order."""

    x: float = Field(description="x component of the vector part (unit quaternion).")
    y: float = Field(description="y component of the vector part (unit quaternion).")
    z: float = Field(description="z component of the vector part (unit quaternion).")
    w: float = Field(description="w, the scalar part (unit quaternion).")


class PoseOutput(BaseModel):
    position: PointOutput = Field(description="Position of the frame's origin, m.")
    orientation: QuaternionOutput = Field(description="Orientation of the frame.")
