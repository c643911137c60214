"""Geometric wire types: Point, Vector3, Quaternion (ROS order), Pose."""

from __future__ import annotations

import math

from pydantic import BaseModel, ConfigDict, Field, model_validator


class Strict(BaseModel):
    """Base of every wire model: unknown fields and non-finite numbers are rejected."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class Vector3(Strict):
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0

    def as_list(self) -> list[float]:
        return [self.x, self.y, self.z]


class Point(Vector3):
    pass


class UnitVector3(Vector3):
    """A direction; must be non-zero and is normalised on input."""

    @model_validator(mode="after")
    def _normalise(self) -> "UnitVector3":
        norm = math.hypot(self.x, self.y, self.z)  # no overflow for huge components
        if not norm > 1e-12 or not math.isfinite(norm):
            raise ValueError("direction must be a non-zero finite vector")
        self.x, self.y, self.z = self.x / norm, self.y / norm, self.z / norm
        return self


class Quaternion(Strict):
    """Orientation as a quaternion in ROS order; non-unit input is normalised."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    w: float = 1.0

    @model_validator(mode="after")
    def _normalise(self) -> "Quaternion":
        norm = math.hypot(self.x, self.y, self.z, self.w)  # no overflow for huge components
        if not norm > 1e-12 or not math.isfinite(norm):
            raise ValueError("quaternion must be non-zero (it is normalised, so any non-zero scale works)")
        self.x, self.y, self.z, self.w = (c / norm for c in (self.x, self.y, self.z, self.w))
        return self


class Pose(Strict):
    position: Point = Field(default_factory=Point)
    orientation: Quaternion = Field(default_factory=Quaternion)
