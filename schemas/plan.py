"""POST /v1/plan request and the Trajectory response (API.md)."""

from __future__ import annotations

from typing import Annotated, Literal, get_args

from pydantic import (
    BaseModel,
    Field,
    NonNegativeFloat,
    PositiveFloat,
    StringConstraints,
    model_validator,
)

from .bounds import MAX_DISTANCE, MIN_ANGULAR_SPEED, MIN_LINEAR_SPEED, MIN_SCALE, MIN_TOLERANCE
from .geometry import Integer, Point, Pose, Quaternion, Strict, UnitVector3
from .robot import JointAcceleration, JointJerk, JointPosition, JointVelocity, Workcell

DEFAULT_LINEAR_SPEED = 0.1  # m/s of the relative motion
DEFAULT_ANGULAR_SPEED = 0.5  # rad/s of the relative motion


class SpeedFields(Strict):
    linear_speed: float = Field(
        default=DEFAULT_LINEAR_SPEED,
        ge=MIN_LINEAR_SPEED,
        le=5.0,
        description="Relative linear speed, m/s.",
    )
    angular_speed: float = Field(
        default=DEFAULT_ANGULAR_SPEED,
        ge=MIN_ANGULAR_SPEED,
        le=10.0,
        description="Relative angular speed, rad/s.",
    )
    keep_speed: bool = Field(
        default=False,
        description="Keep these speeds in the timed trajectory (an insertion at a set rate) "
        "instead of re-timing the segment as fast as the joint limits allow. An approach's "
        "speeds always cap it.",
    )


class ApproachTask(SpeedFields):
    """Bring T_R to `target` through the relative distance Jacobian (eq. 10)."""

    type: Literal["approach"] = Field(description="Task type: 'approach'.")
    target: Pose = Field(description="The goal T_R: tool 2's pose in tool 1's frame.")


class MoveTask(SpeedFields):
    """Follow relative waypoints: straight lines in position, slerp in orientation (eq. 9)."""

    type: Literal["move"] = Field(description="Task type: 'move'.")
    keep_speed: bool = Field(
        default=True,
        description="Run at linear_speed / angular_speed (the default for a move; slower only "
        "where the joint limits need it, with a warning); false: as fast as the limits allow.",
    )
    waypoints: list[Pose] = Field(
        min_length=1,
        max_length=1000,
        description="Successive T_R goals (tool 2's pose in tool 1's frame), joined by straight "
        "lines and slerps from the current T_R.",
    )


class ScrewTask(Strict):
    """Helical relative motion about `axis` through `point` (tool 1's frame): right-handed,
    advancing `pitch` metres per turn along `axis` (eq. 9)."""

    type: Literal["screw"] = Field(description="Task type: 'screw'.")
    axis: UnitVector3 = Field(description="Screw axis direction in tool 1's frame (unit).")
    point: Point = Field(
        default_factory=Point,
        description="A point on the screw axis in tool 1's frame, m; default the origin.",
    )
    pitch: float = Field(
        ge=-1.0, le=1.0, description="Metres per turn; negative for a left-hand thread."
    )
    turns: float = Field(
        ge=-100.0, le=100.0, json_schema_extra={"not": {"const": 0}}, description="Non-zero."
    )
    angular_speed: float = Field(
        default=1.0,
        ge=MIN_ANGULAR_SPEED,
        le=10.0,
        description="Rotation rate about the axis, rad/s.",
    )
    linear_speed: float = Field(
        default=DEFAULT_LINEAR_SPEED,
        ge=MIN_LINEAR_SPEED,
        le=5.0,
        description="Cap on the relative linear speed, m/s.",
    )
    keep_speed: bool = Field(
        default=True,
        description="Keep the thread rate in the timed trajectory (default for a screw).",
    )

    @model_validator(mode="after")
    def _moves(self) -> ScrewTask:
        if self.turns == 0.0:
            raise ValueError("turns must be non-zero")
        return self


class CarryTask(SpeedFields):
    """Both hands carry one object: T_R held at its value (the primary), while the object's
    frame (`object`, in tool 1's frame) follows world waypoints, straight lines in position
    and slerp in orientation (eq. 16's absolute Jacobian made the next task)."""

    type: Literal["carry"] = Field(description="Task type: 'carry'.")
    waypoints: list[Pose] = Field(
        min_length=1, max_length=1000, description="The object frame's world poses."
    )
    object: Pose = Field(default_factory=Pose, description="The object's frame in tool 1's frame.")


Task = Annotated[ApproachTask | MoveTask | ScrewTask | CarryTask, Field(discriminator="type")]


class _OnOneArm(Strict):
    robot: Literal[1, 2] | str = Field(description="1, 2 or the robot's name.")


class AbsolutePoseConstraint(_OnOneArm):
    """Eq. 16, six rows: the arm's tool at a world pose."""

    type: Literal["pose"] = Field(description="Constraint type: 'pose'.")
    target: Pose = Field(description="The arm's tool pose to keep, in the world frame.")


class AbsoluteOrientationConstraint(_OnOneArm):
    """Eq. 16, the three angular rows: the arm's tool at a world orientation."""

    type: Literal["orientation"] = Field(description="Constraint type: 'orientation'.")
    target: Quaternion = Field(
        description="The arm's tool orientation to keep, in the world frame."
    )


class PointingConstraint(_OnOneArm):
    """Eq. 16, two rows: keep `axis` (in the tool frame) parallel to `world_axis` (a washer
    kept upright)."""

    type: Literal["pointing"] = Field(description="Constraint type: 'pointing'.")
    axis: UnitVector3 = Field(description="A direction fixed in the arm's tool frame (unit).")
    world_axis: UnitVector3 = Field(
        description="The world-frame direction `axis` is kept parallel to (unit)."
    )


AbsoluteConstraint = Annotated[
    AbsolutePoseConstraint | AbsoluteOrientationConstraint | PointingConstraint,
    Field(discriminator="type"),
]


def union_tags(union: object) -> frozenset[str]:
    """The `type` values of a discriminated union's members (the tags pydantic puts in an
    error's location)."""
    members = get_args(get_args(union)[0])
    return frozenset(get_args(m.model_fields["type"].annotation)[0] for m in members)


TASK_TYPES = union_tags(Task)
ABSOLUTE_TYPES = union_tags(AbsoluteConstraint)


class Secondary(Strict):
    """Self-motion criteria (section 4), in the null space of the relative task."""

    joint_limit_avoidance: bool = Field(
        default=False,
        description="Self-motion criterion: keep the joints away from their position limits.",
    )
    obstacle_avoidance: bool = Field(
        default=False,
        description="Self-motion criterion: move away from nearby obstacles (collisions are "
        "checked either way).",
    )
    arm_clearance: bool | Annotated[NonNegativeFloat, Field(le=MAX_DISTANCE)] = Field(
        default=False, description="Keep the arms apart: true, or the clearance to keep in metres."
    )
    self_clearance: bool | Annotated[NonNegativeFloat, Field(le=MAX_DISTANCE)] = Field(
        default=False,
        description="Keep each arm's own links apart (adjacent links, pairs that never meet and "
        "workcell.allowed_collisions excepted): true, or the clearance to keep in metres. "
        "Off: self pairs are neither avoided nor checked, and min_self_distance is null.",
    )
    absolute: list[AbsoluteConstraint] = Field(
        default_factory=list,
        max_length=8,
        description="World-frame constraints on one arm's tool (eq. 16), below the relative task.",
    )
    posture: bool = Field(
        default=False, description="Return towards the start configuration (closed paths)."
    )
    self_motion: Literal["constrained", "projected"] = Field(
        default="constrained",
        description="pinv mode: 'constrained' is section 4's least squares on the self-motion "
        "tangent "
        "plane, (J_C P_JR)^+ z_H; 'projected' is eq. 11 as printed, P_JR J_C^+ z_H.",
    )


class JointLimitOverride(Strict):
    joint: str = Field(description="A name from joint_names, e.g. 'left/elbow_joint'.")
    velocity: JointVelocity | None = Field(
        default=None, description="The joint's velocity limit, rad/s or m/s; null: unchanged."
    )
    acceleration: JointAcceleration | None = Field(
        default=None,
        description="The joint's acceleration limit, rad/s^2 or m/s^2; null: unchanged.",
    )
    jerk: JointJerk | None = Field(
        default=None, description="The joint's jerk limit, rad/s^3 or m/s^3; null: unchanged."
    )


Ros2Name = Annotated[str, StringConstraints(min_length=1, max_length=256)]
JointJerks = Annotated[list[JointJerk], Field(min_length=1, max_length=128)]


class Ros2Time(Strict):
    """builtin_interfaces/msg/Time."""

    sec: Integer = Field(ge=0, le=2**31 - 1, description="Seconds (int32), s.")
    nanosec: Integer = Field(ge=0, le=999_999_999, description="Nanoseconds past sec (uint32), ns.")


class Timing(Strict):
    sample_period: PositiveFloat = Field(
        default=0.01,
        ge=0.001,
        le=1.0,
        description="Output sampling period, s; also the planner's integration step.",
    )
    velocity_scale: float = Field(
        default=1.0,
        ge=MIN_SCALE,
        le=1.0,
        description="Fraction of every joint's velocity limit the trajectory may use, 0..1.",
    )
    acceleration_scale: float = Field(
        default=1.0,
        ge=MIN_SCALE,
        le=1.0,
        description="Fraction of every joint's acceleration limit the trajectory may use, 0..1.",
    )
    parameterization: Literal["time_optimal", "integration"] = Field(
        default="time_optimal",
        description="'time_optimal': TOPP-RA over the whole 2-arm path under the limits, "
        "smoothed so that the controller's quintic between samples keeps them (and the jerk "
        "limits); keep-speed tasks run at their speeds; 'integration': the planner's own "
        "steps, untouched.",
    )
    jerk_limits: JointJerk | JointJerks | None = Field(
        default=None,
        description="Jerk limits, rad/s^3 (m/s^3): one value for every joint or one per joint "
        "(joint_names order). Null: the descriptions' (the catalog Panda's published 7500; "
        "none for the others). `limits` entries override them per joint.",
    )
    limits: list[JointLimitOverride] = Field(
        default_factory=list,
        max_length=128,
        description="Per-joint overrides of the descriptions' limits.",
    )
    ros2: bool = Field(
        default=False,
        description="Also return the trajectory as ROS 2 trajectory_msgs/JointTrajectory "
        "messages: one of all the joints (ros2_joint_trajectory) and one per arm "
        "(ros2_per_arm), for one joint_trajectory_controller per arm.",
    )
    ros2_joint_names: dict[Ros2Name, Ros2Name] = Field(
        default_factory=dict,
        max_length=1024,
        description='Joint names as the controllers know them, e.g. {"left/shoulder_pan_joint": '
        "\"shoulder_pan_joint\"}: Tandem's name -> the message's. Joints not named keep "
        "Tandem's name. Names within one message must stay unique.",
    )
    ros2_stamp: Ros2Time | None = Field(
        default=None,
        description="header.stamp of every message: the common time both arms start at "
        "(builtin_interfaces/Time). Null: stamp 0, each controller starts on receipt.",
    )


class PathTolerance(Strict):
    position: PositiveFloat = Field(
        default=5e-4,
        description="Largest distance of the relative position from the commanded path, m.",
    )
    orientation: PositiveFloat = Field(
        default=1e-3,
        description="Largest angle of the relative orientation from the commanded path, rad.",
    )


class Tolerances(Strict):
    position: float = Field(
        default=1e-4,
        ge=MIN_TOLERANCE,
        description="Convergence threshold on the relative position, m.",
    )
    orientation: float = Field(
        default=1e-3,
        ge=MIN_TOLERANCE,
        description="Convergence threshold on the relative orientation, rad.",
    )
    path: PathTolerance = Field(
        default_factory=PathTolerance,
        description="What 'succeeded' promises: every returned sample and a probe 10x denser "
        "between them stay this "
        "close to the commanded relative path (move polylines and slerps, screw helices).",
    )


class PlanRequest(Strict):
    workcell: Workcell = Field(description="The two arms (or one two-tip model) and obstacles.")
    start: list[JointPosition] | None = Field(
        default=None,
        max_length=128,
        description="N joint positions, robot 1's joints first. Default: the home configuration "
        "(each joint at 0, "
        "or at the middle of its range where 0 is outside it).",
    )
    tasks: list[Task] = Field(
        min_length=1, max_length=100, description="The relative tasks, carried out in order."
    )
    secondary: Secondary = Field(
        default_factory=Secondary,
        description="Self-motion criteria and absolute constraints; default none.",
    )
    mode: Literal["pinv", "hqp"] = Field(
        default="pinv",
        description="'pinv': the paper's pseudo-inverse null-space chain; 'hqp': hierarchical "
        "QP with hard joint limits.",
    )
    solver: Literal["proxqp", "osqp", "daqp"] = Field(
        default="proxqp", description="The QP backend in hqp mode (unused in pinv mode)."
    )
    timing: Timing = Field(
        default_factory=Timing, description="Sampling, speed scales and output options."
    )
    tolerances: Tolerances = Field(
        default_factory=Tolerances, description="Convergence and path tolerances."
    )


class TrajectoryPoint(BaseModel):
    positions: list[float] = Field(description="Joint positions in joint_names order, rad or m.")
    velocities: list[float] = Field(
        description="Joint velocities in joint_names order, rad/s or m/s."
    )
    accelerations: list[float] = Field(
        description="Joint accelerations in joint_names order, rad/s^2 or m/s^2."
    )
    time_from_start: float = Field(
        description="Time of this sample from the trajectory's start, s (strictly increasing)."
    )


class SegmentError(BaseModel):
    position: float = Field(
        description="Distance of T_R from the segment's goal where the segment ended, m (a "
        "carry: the object's, or T_R's drift from its hold, whichever is larger)."
    )
    orientation: float = Field(
        description="Angle of T_R from the segment's goal orientation where the segment ended, "
        "rad (a carry: as for position)."
    )


class LevelDiagnostics(BaseModel):
    name: str = Field(
        description="The level: its primary task's name (e.g. 'relative', 'relative_distance', "
        "'object'), or 'absolute' / 'clearance_limits_posture' for the secondary levels."
    )
    max_residual: float = Field(
        description="Largest ||A_k qdot - b_k|| this level was left with over the segment."
    )
    final_residual: float = Field(
        description="||A_k qdot - b_k|| of this level at the segment's last step."
    )


class ActiveConstraint(BaseModel):
    name: str = Field(description="e.g. 'left/elbow_joint position upper', 'arms 3 / 11'.")
    steps: int = Field(description="Integration steps it was active in.")


class SegmentDiagnostics(BaseModel):
    """hqp mode: which level gave way, and which hard constraints bound."""

    levels: list[LevelDiagnostics] = Field(
        description="One entry per level of the hierarchy (the last, damping level excluded)."
    )
    active_constraints: list[ActiveConstraint] = Field(
        description="The hard constraints that were active during the segment, most steps first."
    )


class Segment(BaseModel):
    task: int = Field(
        description="Index into tasks; -1 for the recovery motion that brings a start outside its "
        "limits back inside (hqp)."
    )
    type: str = Field(description="The task's type, or 'recovery'.")
    start_index: int = Field(description="Index into points of the segment's first sample.")
    end_index: int = Field(
        description="Index into points of the segment's last sample (for a task that "
        "completed: at rest at its goal)."
    )
    converged: bool = Field(description="Whether the segment reached its goal without failing.")
    final_error: SegmentError = Field(description="How far from its goal the segment ended.")
    diagnostics: SegmentDiagnostics | None = Field(
        default=None,
        description="hqp mode: per-level residuals and active constraints; null in pinv mode.",
    )


class PathDeviation(BaseModel):
    position: float = Field(
        description="Largest distance of T_R's position from the commanded path, m."
    )
    orientation: float = Field(
        description="Largest angle of T_R's orientation from the commanded path, rad."
    )


class Metrics(BaseModel):
    duration: float = Field(description="time_from_start of the last point, s.")
    max_position_error: float | None = Field(
        description="Max tracking error of move/screw segments against their reference, m."
    )
    max_orientation_error: float | None = Field(description="Same for orientation, rad.")
    min_obstacle_distance: float | None = Field(
        description="Min link-to-obstacle distance, m; null without obstacles."
    )
    min_arm_distance: float | None = Field(
        description="Min distance between the arms' bodies (links and grippers), except hand "
        "against hand (the bodies moving with the held parts, which meet by design), m."
    )
    min_self_distance: float | None = Field(
        default=None,
        description="Min distance between two bodies of one arm over the pairs "
        "self_clearance checks, m; null when self_clearance is off.",
    )
    max_joint_limit_violation: float = Field(
        description="Largest amount by which a sample's joint position is past its limit, rad "
        "or m; 0 when every sample is within the limits."
    )
    compute_time: float = Field(
        description="Wall-clock time spent computing this trajectory (planning, timing, "
        "checking), s."
    )
    max_path_deviation: PathDeviation | None = Field(
        default=None,
        description="Largest distance of T_R from the commanded relative path over the samples and "
        "a probe 10x denser "
        "between them (the quintic a controller interpolates); null when no task commands a path "
        "(approach only).",
    )


class Ros2Duration(BaseModel):
    sec: int = Field(description="builtin_interfaces/Duration sec: whole seconds, s.")
    nanosec: int = Field(
        description="builtin_interfaces/Duration nanosec: nanoseconds past sec, ns (0..999999999)."
    )


class Ros2TrajectoryPoint(BaseModel):
    positions: list[float] = Field(
        description="trajectory_msgs/JointTrajectoryPoint positions, in the message's "
        "joint_names order, rad or m."
    )
    velocities: list[float] = Field(
        description="trajectory_msgs/JointTrajectoryPoint velocities, rad/s or m/s."
    )
    accelerations: list[float] = Field(
        description="trajectory_msgs/JointTrajectoryPoint accelerations, rad/s^2 or m/s^2."
    )
    effort: list[float] = Field(
        default_factory=list,
        description="trajectory_msgs/JointTrajectoryPoint effort: always empty (not planned).",
    )
    time_from_start: Ros2Duration = Field(
        description="trajectory_msgs/JointTrajectoryPoint time_from_start "
        "(builtin_interfaces/Duration)."
    )


class Ros2Header(BaseModel):
    stamp: Ros2Duration = Field(
        default_factory=lambda: Ros2Duration(sec=0, nanosec=0),
        description="std_msgs/Header stamp (builtin_interfaces/Time: sec, nanosec): "
        "timing.ros2_stamp, or 0 (start on receipt).",
    )
    frame_id: str = Field(default="", description="std_msgs/Header frame_id: always empty.")


class Ros2JointTrajectory(BaseModel):
    """trajectory_msgs/msg/JointTrajectory, field for field (stamp 0: start on receipt)."""

    header: Ros2Header = Field(
        default_factory=Ros2Header, description="trajectory_msgs/JointTrajectory header."
    )
    joint_names: list[str] = Field(
        description="trajectory_msgs/JointTrajectory joint_names: Tandem's names in the "
        "message of all joints, renamed by timing.ros2_joint_names in the per-arm messages."
    )
    points: list[Ros2TrajectoryPoint] = Field(
        description="trajectory_msgs/JointTrajectory points, one per trajectory point."
    )


FailureKind = Literal[
    "start_collision",
    "start_limits",
    "unreachable",
    "stalled",
    "tracking",
    "joint_limits",
    "collision",
    "infeasible",
    "timing",
    "numerical",
    "step_limit",
    "deadline",
]


UnreachableCause = Literal["reach", "singular", "joint_limits", "clearance"]


class Failure(BaseModel):
    """Why a plan failed, as a record: the returned points are the checked prefix, at rest."""

    kind: FailureKind = Field(description="What kind of failure it was.")
    task: int | None = Field(
        description="Index into tasks (-1: the recovery motion); null when no task is to blame."
    )
    time: float = Field(
        description="time_from_start where the returned trajectory stops because of it, s."
    )
    detail: str = Field(description="What failed and why, in plain English (as in reason).")
    cause: UnreachableCause | None = Field(
        default=None,
        description="Why a goal is unreachable (kind 'unreachable'): 'reach' (beyond the arms' "
        "reach), 'singular' (an arm stretched: J_R loses rank), 'joint_limits' (joints named in "
        "detail), 'clearance' (body pairs named in detail); null when none was found.",
    )


class Trajectory(BaseModel):
    status: Literal["succeeded", "failed"] = Field(
        description="'succeeded' when every check held; 'failed' otherwise (see reason)."
    )
    reason: str | None = Field(
        default=None, description="Which task failed and why; null when succeeded."
    )
    failure: Failure | None = Field(
        default=None, description="The failure as a record; null when succeeded."
    )
    mode: Literal["pinv", "hqp"] = Field(
        description="The mode the plan was made in (the request's)."
    )
    joint_names: list[str] = Field(
        description="Joints of the combined system in the points' order, as "
        "'<robot name>/<joint name>' (a shared model's shared joints: 'shared/<joint name>')."
    )
    points: list[TrajectoryPoint] = Field(
        description="The timed samples (for a failed plan: the checked prefix, brought to rest)."
    )
    segments: list[Segment] = Field(
        description="One per task planned, in order (after the recovery motion, if any)."
    )
    metrics: Metrics = Field(description="Measurements of the returned trajectory.")
    warnings: list[str] = Field(
        default_factory=list,
        description="Notes on the result that do not fail it (e.g. pinv mode exceeding joint "
        "limits), in plain English.",
    )
    ros2_joint_trajectory: Ros2JointTrajectory | None = Field(
        default=None,
        description="With timing.ros2: the trajectory of all joints as one ROS 2 message, "
        "under Tandem's joint names; null otherwise.",
    )
    ros2_per_arm: list[Ros2JointTrajectory] | None = Field(
        default=None,
        description="With timing.ros2: one message per arm, in the workcell's order, each with "
        "that arm's joints only and the same time_from_start grid (a shared torso's joints "
        "come as a third message); null otherwise.",
    )


class ComparisonRow(BaseModel):
    metric: str = Field(
        description="The metric's name, e.g. 'duration' (s), 'min_arm_distance' (m), "
        "'succeeded' (1 or 0)."
    )
    pinv: float | None = Field(
        description="Its value in pinv mode, in the metric's unit; null where it does not apply."
    )
    hqp: float | None = Field(
        description="Its value in hqp mode, in the metric's unit; null where it does not apply."
    )


class Comparison(BaseModel):
    pinv: Trajectory = Field(description="The request planned in pinv mode.")
    hqp: Trajectory = Field(description="The request planned in hqp mode.")
    table: list[ComparisonRow] = Field(description="The two runs' metrics side by side.")
