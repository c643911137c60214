"""Pydantic v2 wire models of the HTTP contract (API.md)."""

from .geometry import (
    Point,
    PointOutput,
    Pose,
    PoseOutput,
    Quaternion,
    QuaternionOutput,
    UnitVector3,
    Vector3,
)
from .kinematics import Jacobians, KinematicsRequest, KinematicsResponse
from .plan import (
    AbsoluteConstraint,
    ActiveConstraint,
    ApproachTask,
    CarryTask,
    Comparison,
    ComparisonRow,
    Failure,
    JointLimitOverride,
    LevelDiagnostics,
    Metrics,
    MoveTask,
    PathDeviation,
    PathTolerance,
    PlanRequest,
    Ros2Duration,
    Ros2JointTrajectory,
    Ros2TrajectoryPoint,
    ScrewTask,
    Secondary,
    Segment,
    SegmentDiagnostics,
    SegmentError,
    Timing,
    Tolerances,
    Trajectory,
    TrajectoryPoint,
)
from .problem import FieldError, Problem
from .robot import (
    Box,
    Capsule,
    CatalogDescription,
    CatalogEntry,
    DHChain,
    DHDescription,
    DHLink,
    JointLimits,
    Robot,
    RobotDescription,
    SharedArm,
    SharedModel,
    Size,
    Sphere,
    Tool,
    URDFChain,
    URDFDescription,
    Workcell,
)

__all__ = [name for name in dir() if not name.startswith("_")]
