"""POST /v1/scene: what the viewer (GET /viewer) draws of a plan request and its trajectory.

The robots come as their own URDFs (a DH arm's is written from its parameters) with the
joint names mapped, so the page poses them with a URDF loader; the rest is in the world."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from .geometry import Integer, PoseOutput
from .plan import PlanRequest

MeshFormat = Literal["stl", "obj", "dae"]
PairKind = Literal["obstacle", "arm", "self"]
MAX_SCENE_POINTS = 100_000  # a trajectory's samples (the planner's default max_points)


class _Read(BaseModel):
    """Input read from a trajectory as /v1/plan returned it: other fields are ignored, so a
    pasted trajectory works as it is; numbers must be finite."""

    model_config = ConfigDict(extra="ignore", allow_inf_nan=False, strict=True)


class SceneTrajectoryPoint(_Read):
    positions: list[float] = Field(
        max_length=256, description="Joint positions in joint_names order, rad or m."
    )
    velocities: list[float] = Field(
        default_factory=list,
        max_length=256,
        description="Joint velocities in joint_names order, rad/s or m/s (optional).",
    )
    accelerations: list[float] = Field(
        default_factory=list,
        max_length=256,
        description="Joint accelerations in joint_names order, rad/s^2 or m/s^2 (optional).",
    )
    time_from_start: float = Field(ge=0.0, le=1e6, description="s")


class SceneSegment(_Read):
    task: Integer = Field(ge=-1, le=100, description="The task's index in tasks; -1 a recovery.")
    type: str = Field(max_length=32, description="The segment's type: its task's, or 'recovery'.")
    start_index: Integer = Field(
        ge=0, description="Index into points of the segment's first sample."
    )
    end_index: Integer = Field(ge=0, description="Index into points of the segment's last sample.")


class SceneTrajectory(_Read):
    joint_names: list[str] = Field(
        max_length=256, description="The trajectory's joint names, in its points' order."
    )
    points: list[SceneTrajectoryPoint] = Field(
        min_length=1, max_length=MAX_SCENE_POINTS, description="The timed samples."
    )
    segments: list[SceneSegment] = Field(
        default_factory=list,
        max_length=10_000,
        description="The trajectory's segments (their commanded paths are drawn).",
    )


class SceneRequest(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)

    request: PlanRequest = Field(description="The plan request: its workcell and tasks.")
    trajectory: SceneTrajectory | None = Field(
        default=None,
        description="A trajectory of this request (the body /v1/plan returned); without one "
        "the scene is the workcell at `start`.",
    )


class SceneJoint(BaseModel):
    name: str = Field(description="The trajectory's joint name, e.g. 'left/elbow_joint'.")
    index: int = Field(description="Its column in the trajectory's positions.")
    urdf_joint: str = Field(description="The joint of `urdf` it drives.")


class SceneCapsule(BaseModel):
    link: str = Field(description="The URDF link it moves with.")
    a: list[float] = Field(description="m, in the link's frame")
    b: list[float] = Field(description="m, in the link's frame")
    radius: float = Field(description="m")


class SceneMesh(BaseModel):
    url: str = Field(
        description="Relative to the service root (viewer/meshes/...), or a data: URL (a "
        "request's own mesh)."
    )
    format: MeshFormat = Field(description="The mesh file's format, from its URI's extension.")


class SceneTool(BaseModel):
    arm: int = Field(description="0 or 1: tool 1 or tool 2.")
    name: str = Field(description="The arm's name.")
    tip_link: str = Field(description="The URDF link the tool is fixed to.")
    pose: PoseOutput = Field(description="The tool (held part's) frame in tip_link.")
    parts: list[dict[str, Any]] = Field(description="The held part's shapes, in the tool frame.")


class SceneRobot(BaseModel):
    name: str = Field(description="The arm's name, or 'model' for a shared model.")
    urdf: str = Field(description="The URDF document the page loads.")
    base_link: str = Field(description="The URDF link `base` places in the world.")
    base: PoseOutput = Field(description="base_link's pose in the world.")
    joints: list[SceneJoint] = Field(
        description="The URDF joints the trajectory drives, each with its column."
    )
    geometry: Literal["urdf", "capsules"] = Field(
        description="What the planner checks: the URDF's <collision> elements, or capsules."
    )
    capsules: list[SceneCapsule] = Field(description="With geometry 'capsules'.")
    meshes: dict[str, SceneMesh] = Field(description="Each mesh URI of the URDF, to load.")
    tools: list[SceneTool] = Field(
        description="The tools this robot carries: one, or two for a shared model."
    )


class ScenePath(BaseModel):
    segment: int = Field(description="Index into the trajectory's segments.")
    task: int = Field(description="Index into the request's tasks.")
    type: str = Field(description="The task's type.")
    frame: Literal["tool1", "world"] = Field(
        description="tool1: tool 2's commanded path in tool 1's frame (it moves with tool 1); "
        "world: a carried object's."
    )
    positions: list[list[float]] = Field(description="m")
    axes: list[list[list[float]]] = Field(
        description="Orientation frames along the path: per pose the x, y, z axes (unit)."
    )


class SceneApproach(BaseModel):
    kind: PairKind = Field(
        description="The kind of pair: 'obstacle' (a body and an obstacle), 'arm' (bodies of "
        "the two arms), 'self' (two bodies of one arm)."
    )
    distance: float = Field(description="m; negative: overlapping")
    time: float = Field(description="s")
    sample: int = Field(description="Index into the trajectory's points where it occurs.")
    between: tuple[str, str] = Field(description="The two bodies' names.")
    points: tuple[list[float], list[float]] = Field(description="The witness points, world m.")


class SceneLimitMark(BaseModel):
    joint: str = Field(description="The joint's name, from joint_names.")
    time: float = Field(description="s, where it comes closest")
    margin: float = Field(description="rad or m to the nearer limit (negative: past it)")
    side: Literal["lower", "upper"] = Field(description="Which limit it comes near.")


class Scene(BaseModel):
    robots: list[SceneRobot] = Field(description="Two robots, or one model with two tools.")
    obstacles: list[dict[str, Any]] = Field(description="As in the request, world frame.")
    joint_names: list[str] = Field(
        description="Joints of the combined system ('<robot name>/<joint name>'), the order of "
        "start and of the limit lists."
    )
    lower: list[float | None] = Field(
        description="Lower position limits, rad or m, in joint_names order; null: continuous."
    )
    upper: list[float | None] = Field(
        description="Upper position limits, rad or m, in joint_names order; null: continuous."
    )
    velocity: list[float] = Field(description="rad/s or m/s")
    acceleration: list[float] = Field(description="rad/s^2 or m/s^2")
    near_limit: float = Field(description="A joint is marked within this share of its range.")
    start: list[float] = Field(description="The request's start configuration.")
    commanded: list[ScenePath] = Field(
        description="The commanded path of each task's segment (an approach's: from "
        "its start to its goal)."
    )
    tool_paths: list[list[list[float]]] = Field(
        description="The two tools' world positions along the trajectory (at most 2,000 each)."
    )
    closest: list[SceneApproach] = Field(description="The closest approach of each kind.")
    limit_marks: list[SceneLimitMark] = Field(description="Joints that come near a limit.")
