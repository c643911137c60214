"""Robot descriptions (DH, URDF, catalog) and the two-arm workcell."""

from __future__ import annotations

from typing import Annotated, Any, Literal, get_args

from pydantic import Discriminator, Field, Tag, model_validator
from pydantic import Strict as StrictType

from .bounds import (
    MAX_DH_ANGLE,
    MAX_DISTANCE,
    MAX_JOINT_ACCELERATION,
    MAX_JOINT_JERK,
    MAX_JOINT_POSITION,
    MAX_JOINT_VELOCITY,
    MIN_JOINT_ACCELERATION,
    MIN_JOINT_JERK,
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
JointJerk = Annotated[
    float, Field(ge=MIN_JOINT_JERK, le=MAX_JOINT_JERK, description="rad/s^3 or m/s^3")
]


class DHLink(Strict):
    """One DH row. Standard: A = Rz(theta) Tz(d) Tx(a) Rx(alpha).
    Modified (Craig): A = Rx(alpha) Tx(a) Rz(theta) Tz(d), with a and alpha of the previous link.
    theta = theta_offset + q for a revolute joint; d = d + q for a prismatic one."""

    a: Coordinate = Field(description="Link length a (along x), m.")
    alpha: DHAngle = Field(description="Link twist alpha (about x), rad.")
    d: Coordinate = Field(
        description="Link offset d (along z), m; a prismatic joint's variable is added to it."
    )
    theta_offset: DHAngle = Field(
        default=0.0,
        description="Joint angle theta at q = 0 (about z), rad; a revolute joint's variable is "
        "added to it.",
    )
    joint_type: Literal["revolute", "prismatic"] = Field(
        default="revolute",
        description="'revolute': q turns theta (rad); 'prismatic': q extends d (m).",
    )
    lower: JointPosition = Field(description="Lower position limit of q, rad or m.")
    upper: JointPosition = Field(description="Upper position limit of q, rad or m.")
    velocity: JointVelocity = Field(description="Velocity limit of q, rad/s or m/s.")
    acceleration: JointAcceleration = Field(
        description="Acceleration limit of q, rad/s^2 or m/s^2."
    )

    @model_validator(mode="after")
    def _ordered_limits(self) -> DHLink:
        if not self.upper - self.lower >= MIN_JOINT_RANGE:
            raise ValueError(f"upper must exceed lower by at least {MIN_JOINT_RANGE:g}")
        return self


class DHChain(Strict):
    convention: Literal["standard", "modified"] = Field(
        description="'standard' DH, or 'modified' (Craig) DH, where a and alpha are the "
        "previous link's."
    )
    links: list[DHLink] = Field(
        min_length=1, max_length=64, description="One DH row per joint, from base to tip."
    )


class URDFChain(Strict):
    xml: str = Field(min_length=1, max_length=2_000_000, description="The URDF document (XML).")
    base_link: str = Field(
        min_length=1, description="The URDF link the arm's chain starts at (its base frame)."
    )
    tip_link: str = Field(
        min_length=1,
        description="The URDF link the chain ends at: the arm's last frame, that `tool` is in.",
    )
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
    dh: DHChain = Field(description="The arm as a Denavit-Hartenberg table.")


class URDFDescription(Strict):
    urdf: URDFChain = Field(
        description="The arm as the chain of a URDF from base_link to tip_link; limits come "
        "from the URDF."
    )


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
    type: Literal["sphere"] = Field(description="Shape type: 'sphere'.")
    center: Point = Field(
        default_factory=Point, description="Sphere centre in the tool frame, m; default origin."
    )
    radius: Length


class PartBox(Strict):
    type: Literal["box"] = Field(description="Shape type: 'box'.")
    pose: Pose = Field(
        default_factory=Pose, description="The box's centre and orientation in the tool frame."
    )
    size: Size = Field(description="Full edge lengths along the box's own x, y, z, m.")


class PartCylinder(Strict):
    type: Literal["cylinder"] = Field(description="Shape type: 'cylinder'.")
    pose: Pose = Field(default_factory=Pose, description="The axis is the pose's z.")
    radius: Length
    length: Length


class PartCapsule(Strict):
    type: Literal["capsule"] = Field(description="Shape type: 'capsule'.")
    a: Point = Field(description="One end of the capsule's axis segment in the tool frame, m.")
    b: Point = Field(description="The other end of the axis segment in the tool frame, m.")
    radius: Length


class PartMesh(Strict):
    type: Literal["mesh"] = Field(description="Shape type: 'mesh'.")
    pose: Pose = Field(default_factory=Pose, description="The mesh's frame in the tool frame.")
    data: str = Field(max_length=MAX_MESH_BASE64, description="The file, base64.")
    format: Literal["stl", "obj", "dae"] = Field(
        default="stl", description="The file's format: STL, OBJ or DAE (COLLADA)."
    )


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
    description: RobotDescription = Field(
        description="The arm's kinematic model: exactly one of 'dh', 'urdf' or 'catalog'."
    )
    base: Pose = Field(default_factory=Pose, description="Base pose in the world (B1, B2).")
    tool: Tool = Field(
        default_factory=Tool, description="Held part's frame in the arm's last frame (Tl1, Tl2)."
    )
    link_radius: Length | list[Length] = Field(
        default=0.05, description="Capsule radius of every link, or one per link."
    )
    srdf: str | None = Field(
        default=None,
        min_length=1,
        max_length=1_000_000,
        description="A MoveIt SRDF of this robot: its <disable_collisions link1 link2/> pairs "
        "join workcell.allowed_collisions as '<robot>/<link>' pairs (pairs naming a link "
        "with no body here, such as a Panda's fingers, are skipped).",
    )
    collision: Literal["auto", "urdf", "capsules"] = Field(
        default="auto",
        description="The collision model: 'urdf', the URDF's <collision> elements (catalog "
        "URDF robots carry their meshes); 'capsules', a link_radius capsule per link; "
        "'auto', the URDF's where it has them, else the capsules (DH arms).",
    )


class Sphere(Strict):
    type: Literal["sphere"] = Field(description="Obstacle type: 'sphere'.")
    center: Point = Field(description="Sphere centre in the world frame, m.")
    radius: Length


class Capsule(Strict):
    type: Literal["capsule"] = Field(description="Obstacle type: 'capsule'.")
    a: Point = Field(description="One end of the capsule's axis segment in the world frame, m.")
    b: Point = Field(description="The other end of the axis segment in the world frame, m.")
    radius: Length


class Box(Strict):
    type: Literal["box"] = Field(description="Obstacle type: 'box'.")
    pose: Pose = Field(
        default_factory=Pose, description="The box's centre and orientation in the world."
    )
    size: Size = Field(description="Full edge lengths along the box's own x, y, z, m.")


Obstacle = Annotated[Sphere | Capsule | Box, Field(discriminator="type")]


BodyName = Annotated[str, Field(min_length=3, max_length=256)]


class SharedModelURDF(Strict):
    xml: str = Field(min_length=1, max_length=2_000_000, description="The URDF document (XML).")
    base_link: str = Field(
        min_length=1, description="The URDF link both arms' chains start at (the model's base)."
    )
    acceleration: JointAcceleration | None = Field(
        default=None, description="Every joint's acceleration limit; default 10 rad/s^2 (m/s^2)."
    )


class SharedModelDescription(Strict):
    urdf: SharedModelURDF = Field(description="The model as a URDF; limits come from the URDF.")


class SharedArm(Strict):
    name: str = Field(
        pattern=r"^[A-Za-z0-9_.-]+$",
        max_length=64,
        description="The arm's name: prefix of its own joints' names ('<name>/<joint>').",
    )
    tip_link: str = Field(
        min_length=1, description="The URDF link this arm's chain ends at (its last frame)."
    )
    tool: Tool = Field(default_factory=Tool, description="Held part's frame in the tip link.")


class SharedModel(Strict):
    """One robot with two arms (a torso, a waist): the joints on the way to both tips are
    shared, named shared/<joint>, and come first."""

    description: SharedModelDescription = Field(description="The model: one URDF.")
    base: Pose = Field(default_factory=Pose, description="The base link's pose in the world.")
    arms: list[SharedArm] = Field(
        min_length=2, max_length=2, description="The two arms, arm 1 (tool 1) first."
    )
    link_radius: Length = Field(default=0.05, description="Capsule radius of every link.")


# A JSON array read as a pair (strict mode takes only Python tuples).
BodyPair = Annotated[tuple[BodyName, BodyName], StrictType(False)]


class Workcell(Strict):
    """Two robots, or one model with two tips (exactly one of them)."""

    robots: list[Robot] | None = Field(
        default=None,
        min_length=2,
        max_length=2,
        description="The two arms, robot 1 first (or give model instead).",
    )
    model: SharedModel | None = Field(
        default=None, description="Instead of robots: one model with two tips."
    )
    obstacles: list[Obstacle] = Field(
        default_factory=list,
        max_length=256,
        description="Fixed obstacles, in the world frame.",
    )
    allowed_collisions: list[BodyPair] = Field(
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
    lower: float | None = Field(
        description="Lower position limit, rad or m; null for a continuous joint."
    )
    upper: float | None = Field(
        description="Upper position limit, rad or m; null for a continuous joint."
    )
    velocity: float = Field(description="Velocity limit, rad/s or m/s.")
    acceleration: float = Field(description="Acceleration limit, rad/s^2 or m/s^2.")
    jerk: float | None = Field(
        default=None, description="Jerk limit, rad/s^3 or m/s^3; null: none published."
    )


class CatalogEntry(Strict):
    name: str = Field(description='The model\'s name, as used in {"catalog": name}.')
    description: str = Field(description="What the model is and where it comes from.")
    joint_count: int = Field(description="Number of joints of the arm, count.")
    joint_names: list[str] = Field(
        description="The arm's joint names from base to tip, without the robot-name prefix."
    )
    limits: list[JointLimits] = Field(description="Each joint's limits, in joint_names order.")
