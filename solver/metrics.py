"""Metrics computed on the final (timed, resampled) trajectory (API.md), by forward
kinematics of its samples."""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin

import schemas

from .clearance import Clearance
from .errors import NO_DEADLINE, Deadline
from .planner import SegmentOutcome
from .sequence import error_norms
from .workcell import Workcell


def joint_limit_violation(workcell: Workcell, positions: np.ndarray) -> float:
    over = np.maximum(positions - workcell.upper, workcell.lower - positions)
    return float(max(over.max(initial=0.0), 0.0))


def sample_kinematics(workcell: Workcell, clearance: Clearance, positions: np.ndarray, deadline: Deadline = NO_DEADLINE
                      ) -> tuple[list[pin.SE3], float | None, float]:
    """One forward-kinematics pass over the samples: T_R at each, and the minimum
    link-to-obstacle (None without obstacles) and arm-to-arm distances."""
    relative_poses = []
    min_obstacle, min_arm = None, np.inf
    for k, q in enumerate(positions):
        if k % 64 == 0:
            deadline.check()
        T1, T2 = workcell.tool_poses(q)
        relative_poses.append(T1.actInv(T2))
        obstacle, arm = clearance.minimum_distances()  # reads the link placements just computed
        if obstacle is not None:
            min_obstacle = obstacle if min_obstacle is None else min(min_obstacle, obstacle)
        min_arm = min(min_arm, arm)
    return relative_poses, min_obstacle, float(min_arm)


def tracking_errors(relative_poses: list[pin.SE3], tau: np.ndarray, segments: list[SegmentOutcome],
                    bounds: list[tuple[int, int]]) -> tuple[float | None, float | None]:
    """Max distance of T_R from the move/screw reference at each sample's reference time."""
    worst_position = worst_orientation = None
    for segment, (first, last) in zip(segments, bounds):
        if segment.reference is None:
            continue
        worst_position = worst_position or 0.0
        worst_orientation = worst_orientation or 0.0
        for k in range(first, last + 1):
            # A segment's first and last samples are shared with its neighbours (at rest).
            local = 0.0 if k == first else segment.reference.duration if k == last else tau[k]
            target, _ = segment.reference.at(local)
            position, orientation = error_norms(target, relative_poses[k])
            worst_position = max(worst_position, position)
            worst_orientation = max(worst_orientation, orientation)
    return worst_position, worst_orientation


def trajectory_metrics(workcell: Workcell, clearance: Clearance, times: np.ndarray, positions: np.ndarray, tau: np.ndarray,
                       segments: list[SegmentOutcome], bounds: list[tuple[int, int]], compute_started: float,
                       deadline: Deadline = NO_DEADLINE) -> schemas.Metrics:
    relative_poses, min_obstacle, min_arm = sample_kinematics(workcell, clearance, positions, deadline)
    max_position, max_orientation = tracking_errors(relative_poses, tau, segments, bounds)
    return schemas.Metrics(
        duration=float(times[-1]),
        max_position_error=max_position,
        max_orientation_error=max_orientation,
        min_obstacle_distance=min_obstacle,
        min_arm_distance=min_arm,
        max_joint_limit_violation=joint_limit_violation(workcell, positions),
        compute_time=time.perf_counter() - compute_started,
    )
