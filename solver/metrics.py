"""Metrics computed on the final trajectory (API.md), from forward kinematics."""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin

import schemas

from .clearance import Clearance
from .jacobians import KinematicState
from .planner import PathOutcome
from .sequence import error_norms
from .workcell import Workcell


def joint_limit_violation(workcell: Workcell, path: np.ndarray) -> float:
    over = np.maximum(path - workcell.upper, workcell.lower - path)
    return float(max(over.max(initial=0.0), 0.0))


def tracking_errors(workcell: Workcell, outcome: PathOutcome) -> tuple[float | None, float | None]:
    """Max distance of T_R from the move/screw reference at each point's reference time."""
    worst_position = worst_orientation = None
    for segment in outcome.segments:
        if segment.reference is None:
            continue
        worst_position = worst_position or 0.0
        worst_orientation = worst_orientation or 0.0
        for k in range(segment.start_index, segment.end_index + 1):
            T_R = KinematicState(workcell, outcome.path[k]).relative_pose
            tau = outcome.tau[k] if k > segment.start_index else 0.0
            target, _ = segment.reference.at(tau)
            position, orientation = error_norms(target, T_R)
            worst_position = max(worst_position, position)
            worst_orientation = max(worst_orientation, orientation)
    return worst_position, worst_orientation


def minimum_distances(workcell: Workcell, clearance: Clearance, path: np.ndarray) -> tuple[float | None, float]:
    min_obstacle, min_arm = None, np.inf
    for q in path:
        pin.forwardKinematics(workcell.model, workcell.data, q)
        obstacle, arm = clearance.minimum_distances()
        if obstacle is not None:
            min_obstacle = obstacle if min_obstacle is None else min(min_obstacle, obstacle)
        min_arm = min(min_arm, arm)
    return min_obstacle, float(min_arm)


def trajectory_metrics(workcell: Workcell, clearance: Clearance, outcome: PathOutcome, times: np.ndarray,
                       compute_started: float) -> schemas.Metrics:
    max_position, max_orientation = tracking_errors(workcell, outcome)
    min_obstacle, min_arm = minimum_distances(workcell, clearance, outcome.path)
    return schemas.Metrics(
        duration=float(times[-1]),
        max_position_error=max_position,
        max_orientation_error=max_orientation,
        min_obstacle_distance=min_obstacle,
        min_arm_distance=min_arm,
        max_joint_limit_violation=joint_limit_violation(workcell, outcome.path),
        compute_time=time.perf_counter() - compute_started,
    )
