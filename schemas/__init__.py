"""Pydantic v2 wire models of the HTTP contract (API.md)."""

from .geometry import Point, PointOutput, Pose, PoseOutput, Quaternion, QuaternionOutput, UnitVector3, Vector3
from .kinematics import Jacobians, KinematicsRequest, KinematicsResponse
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
    Size,
    Sphere,
    URDFChain,
    URDFDescription,
    Workcell,
)

from .plan import (
    AbsoluteConstraint,
    ActiveConstraint,
    Comparison,
    ComparisonRow,
    Failure,
    JointLimitOverride,
    LevelDiagnostics,
    Ros2Duration,
    Ros2JointTrajectory,
    Ros2TrajectoryPoint,
    SegmentDiagnostics,
    ApproachTask,
    Metrics,
    MoveTask,
    PathDeviation,
    PathTolerance,
    PlanRequest,
    ScrewTask,
    Secondary,
    Segment,
    SegmentError,
    Timing,
    Tolerances,
    Trajectory,
    TrajectoryPoint,
)

__all__ = [name for name in dir() if not name.startswith("_")]
