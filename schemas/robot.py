"""Robot descriptions (DH, URDF, catalog) and the two-arm workcell."""

from __future__ import annotations

from typing import Annotated, Any, Literal, get_args

from pydantic import Discriminator, Field, Tag, model_validator

from .bounds import (
    MAX_DH_ANGLE,
    MAX_DISTANCE,
    MAX_JOINT_ACCELERATION,
    MAX_JOINT_POSITION,
    MAX_JOINT_VELOCITY,
    MIN_JOINT_ACCELERATION,
    MIN_JOINT_RANGE,
    MIN_JOINT_VELOCITY,
)
from .geometry import Coordinate, Point, Pose, Strict, Vector3

MAX_MESH_BASE64 = 8_000_000  # characters of one inline mesh (6 MB of file); the body cap is lower

CatalogName = Literal["ur5", "panda", "puma560"]  # solver.catalog.CATALOG's keys (a test checks)
CATALOG_NAMES = get_args(CatalogName)

Length = Annotated[float, Field(gt=0.0, le=MAX_DISTANCE, description="m, positive, at most 1 km")]
DHAngle = Annotated[
    float, Field(ge=-MAX_DH_ANGLE, le=MAX_DH_ANGLE, description="rad, within two turns")
]
JointPosition = Annotated[
    float, Field(ge=-MAX_JOINT_POSITION, le=MAX_JOINT_POSITION, description="rad or m")
]
JointVelocity = Annotated[
    float, Field(ge=MIN_JOINT_VELOCITY, le=MAX_JOINT_VELOCITY, description="rad/s or m/s")
]
JointAcceleration = Annotated[
    float,
    Field(ge=MIN_JOINT_ACCELERATION, le=MAX_JOINT_ACCELERATION, description="rad/s^2 or m/s^2"),
]


class DHLink(Strict):
    """One DH row. Standard: A = Rz(theta) Tz(d) Tx(a) Rx(alpha).
    Modified (Craig): A = Rx(alpha) Tx(a) Rz(theta) Tz(d), with a and alpha of the previous link.
    theta = theta_offset + q for a revolute joint; d = d + q for a prismatic one."""

    a: Coordinate
    alpha: DHAngle
    d: Coordinate
    theta_offset: DHAngle = 0.0
    joint_type: Literal["revolute", "prismatic"] = "revolute"
    lower: JointPosition
    upper: JointPosition
    velocity: JointVelocity
    acceleration: JointAcceleration

    @model_validator(mode="after")
    def _ordered_limits(self) -> DHLink:
        if not self.upper - self.lower >= MIN_JOINT_RANGE:
            raise ValueError(f"upper must exceed lower by at least {MIN_JOINT_RANGE:g}")
        return self


class DHChain(Strict):
    convention: Literal["standard", "modified"]
    links: list[DHLink] = Field(min_length=1, max_length=64)


class URDFChain(Strict):
    xml: str = Field(min_length=1, max_length=2_000_000)
    base_link: str = Field(min_length=1)
    tip_link: str = Field(min_length=1)
    acceleration: JointAcceleration | list[JointAcceleration] | None = Field(
        default=None,
        description="Acceleration limit(s), which URDF cannot express: one value for every "
        "joint or one per chain joint. Default 10 rad/s^2 (m/s^2).",
    )
    meshes: dict[
        Annotated[str, Field(max_length=1000)],
        Annotated[str, Field(max_length=MAX_MESH_BASE64)],
    ] = Field(
        default_factory=dict,
        max_length=64,
        description="The collision meshes (STL, OBJ, DAE) by their URI as written in the URDF, "
        "each the base64 of the file. A mesh the URDF names is read from here only.",
    )


class DHDescription(Strict):
    dh: DHChain


class URDFDescription(Strict):
    urdf: URDFChain


class CatalogDescription(Strict):
    catalog: CatalogName = Field(description="A name listed by GET /v1/robots.")


DESCRIPTION_KEYS = ("dh", "urdf", "catalog")


def _description_key(value: Any) -> str | None:
    """The one key of a description; None (an error) for none or several."""
    if isinstance(value, dict):
        return (
            next(iter(value)) if len(value) == 1 and next(iter(value)) in DESCRIPTION_KEYS else None
        )
    for key, model in zip(DESCRIPTION_KEYS, (DHDescription, URDFDescription, CatalogDescription)):
        if isinstance(value, model):
            return key
    return None


RobotDescription = Annotated[
    Annotated[DHDescription, Tag("dh")]
    | Annotated[URDFDescription, Tag("urdf")]
    | Annotated[CatalogDescription, Tag("catalog")],
    Discriminator(
        _description_key,
        custom_error_type="description_keys",
        custom_error_message="description must have exactly one of the keys 'dh', 'urdf', "
        "'catalog'",
    ),
]


class Size(Vector3):
    """Extents along x, y and z, each positive."""

    x: Length
    y: Length
    z: Length


class PartSphere(Strict):
    type: Literal["sphere"]
    center: Point = Field(default_factory=Point)
    radius: Length


class PartBox(Strict):
    type: Literal["box"]
    pose: Pose = Field(default_factory=Pose)
    size: Size


class PartCylinder(Strict):
    type: Literal["cylinder"]
    pose: Pose = Field(default_factory=Pose, description="The axis is the pose's z.")
    radius: Length
    length: Length


class PartCapsule(Strict):
    type: Literal["capsule"]
    a: Point
    b: Point
    radius: Length


class PartMesh(Strict):
    type: Literal["mesh"]
    pose: Pose = Field(default_factory=Pose)
    data: str = Field(max_length=MAX_MESH_BASE64, description="The file, base64.")
    format: Literal["stl", "obj", "dae"] = "stl"


PartShape = Annotated[
    PartSphere | PartBox | PartCylinder | PartCapsule | PartMesh, Field(discriminator="type")
]


class Tool(Pose):
    """The held part's frame in the arm's last frame, and the part's shapes in that frame."""

    geometry: list[PartShape] = Field(
        default_factory=list,
        max_length=16,
        description="The held part as shapes in the tool frame: it takes part in obstacle and "
        "arm clearance (the two parts may meet: the tasks bring them together).",
    )


class Robot(Strict):
    name: str | None = Field(
        default=None,
        pattern=r"^[A-Za-z0-9_.-]+$",
        max_length=64,
        description="Prefix of the joint names; default robot1 / robot2.",
    )
    description: RobotDescription
    base: Pose = Field(default_factory=Pose, description="Base pose in the world (B1, B2).")
    tool: Tool = Field(
        default_factory=Tool, description="Held part's frame in the arm's last frame (Tl1, Tl2)."
    )
    link_radius: Length | list[Length] = Field(
        default=0.05, description="Capsule radius of every link, or one per link."
    )
    collision: Literal["auto", "urdf", "capsules"] = Field(
        default="auto",
        description="The collision model: 'urdf', the URDF's <collision> elements (catalog "
        "URDF robots carry their meshes); 'capsules', a link_radius capsule per link; "
        "'auto', the URDF's where it has them, else the capsules (DH arms).",
    )


class Sphere(Strict):
    type: Literal["sphere"]
    center: Point
    radius: Length


class Capsule(Strict):
    type: Literal["capsule"]
    a: Point
    b: Point
    radius: Length


class Box(Strict):
    type: Literal["box"]
    pose: Pose = Field(default_factory=Pose)
    size: Size


Obstacle = Annotated[Sphere | Capsule | Box, Field(discriminator="type")]


BodyName = Annotated[str, Field(min_length=3, max_length=256)]


class SharedModelURDF(Strict):
    xml: str = Field(min_length=1, max_length=2_000_000)
    base_link: str = Field(min_length=1)
    acceleration: JointAcceleration | None = Field(
        default=None, description="Every joint's acceleration limit; default 10 rad/s^2 (m/s^2)."
    )


class SharedModelDescription(Strict):
    urdf: SharedModelURDF


class SharedArm(Strict):
    name: str = Field(pattern=r"^[A-Za-z0-9_.-]+$", max_length=64)
    tip_link: str = Field(min_length=1)
    tool: Tool = Field(default_factory=Tool, description="Held part's frame in the tip link.")


class SharedModel(Strict):
    """One robot with two arms (a torso, a waist): the joints on the way to both tips are
    shared, named shared/<joint>, and come first."""

    description: SharedModelDescription
    base: Pose = Field(default_factory=Pose, description="The base link's pose in the world.")
    arms: list[SharedArm] = Field(min_length=2, max_length=2)
    link_radius: Length = Field(default=0.05, description="Capsule radius of every link.")


class Workcell(Strict):
    """Two robots, or one model with two tips (exactly one of them)."""

    robots: list[Robot] | None = Field(default=None, min_length=2, max_length=2)
    model: SharedModel | None = Field(
        default=None, description="Instead of robots: one model with two tips."
    )
    obstacles: list[Obstacle] = Field(default_factory=list, max_length=256)
    allowed_collisions: list[tuple[BodyName, BodyName]] = Field(
        default_factory=list,
        max_length=1024,
        description="Pairs of one arm's bodies self_clearance leaves alone, as "
        "'<robot>/<link>' ('<robot>/gripper' and '<robot>/part' for the tool and the held "
        "part).",
    )

    @model_validator(mode="after")
    def _one_description(self) -> Workcell:
        if (self.robots is None) == (self.model is None):
            raise ValueError("give either robots (two) or model (one robot with two tips)")
        return self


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
