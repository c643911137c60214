"""Robot descriptions (DH, URDF, catalog) and the two-arm workcell."""

from __future__ import annotations

from typing import Annotated, Literal, Union

from pydantic import Field, PositiveFloat, model_validator

from .geometry import Point, Pose, Strict, Vector3


class DHLink(Strict):
    """One DH row. Standard: A = Rz(theta) Tz(d) Tx(a) Rx(alpha).
    Modified (Craig): A = Rx(alpha) Tx(a) Rz(theta) Tz(d), with a and alpha of the previous link.
    theta = theta_offset + q for a revolute joint; d = d + q for a prismatic one."""

    a: float
    alpha: float
    d: float
    theta_offset: float = 0.0
    joint_type: Literal["revolute", "prismatic"] = "revolute"
    lower: float
    upper: float
    velocity: PositiveFloat
    acceleration: PositiveFloat

    @model_validator(mode="after")
    def _ordered_limits(self) -> "DHLink":
        if not self.lower < self.upper:
            raise ValueError("lower must be below upper")
        return self


class DHChain(Strict):
    convention: Literal["standard", "modified"]
    links: list[DHLink] = Field(min_length=1, max_length=64)


class URDFChain(Strict):
    xml: str = Field(min_length=1, max_length=2_000_000)
    base_link: str = Field(min_length=1)
    tip_link: str = Field(min_length=1)
    acceleration: PositiveFloat | list[PositiveFloat] | None = Field(
        default=None,
        description="Acceleration limit(s), which URDF cannot express: one value for every "
        "joint or one per chain joint. Default 10 rad/s^2 (m/s^2).",
    )


class RobotDescription(Strict):
    """Exactly one of dh, urdf or catalog."""

    dh: DHChain | None = None
    urdf: URDFChain | None = None
    catalog: str | None = Field(default=None, min_length=1, description="A name listed by GET /v1/robots.")

    @model_validator(mode="after")
    def _exactly_one(self) -> "RobotDescription":
        given = [k for k in ("dh", "urdf", "catalog") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("description must have exactly one of the keys 'dh', 'urdf', 'catalog'")
        return self


class Robot(Strict):
    name: str | None = Field(
        default=None,
        pattern=r"^[A-Za-z0-9_.-]+$",
        max_length=64,
        description="Prefix of the joint names; default robot1 / robot2.",
    )
    description: RobotDescription
    base: Pose = Field(default_factory=Pose, description="Base pose in the world (B1, B2).")
    tool: Pose = Field(default_factory=Pose, description="Held part's frame in the arm's last frame (Tl1, Tl2).")
    link_radius: PositiveFloat | list[PositiveFloat] = Field(
        default=0.05, description="Capsule radius of every link, or one per link."
    )


class Sphere(Strict):
    type: Literal["sphere"]
    center: Point
    radius: PositiveFloat


class Capsule(Strict):
    type: Literal["capsule"]
    a: Point
    b: Point
    radius: PositiveFloat


class Box(Strict):
    type: Literal["box"]
    pose: Pose = Field(default_factory=Pose)
    size: Vector3

    @model_validator(mode="after")
    def _positive_size(self) -> "Box":
        if min(self.size.x, self.size.y, self.size.z) <= 0.0:
            raise ValueError("box size must be positive along x, y and z")
        return self


Obstacle = Annotated[Union[Sphere, Capsule, Box], Field(discriminator="type")]


class Workcell(Strict):
    robots: list[Robot] = Field(min_length=2, max_length=2)
    obstacles: list[Obstacle] = Field(default_factory=list, max_length=256)


class JointLimits(Strict):
    lower: float | None = Field(description="null for a continuous joint")
    upper: float | None = Field(description="null for a continuous joint")
    velocity: float
    acceleration: float


class CatalogEntry(Strict):
    name: str
    description: str
    joint_count: int
    joint_names: list[str]
    limits: list[JointLimits]
