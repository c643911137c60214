"""Metrics of the returned trajectory (API.md): the verifier's measurements (forward
kinematics of the samples and the probe between them) and the tracking errors against the
planner's references."""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin

import schemas

from .planner import SegmentOutcome
from .sequence import error_norms
from .timing import Timed
from .verify import Verdict


def tracking_errors(
    relative_poses: list[pin.SE3],
    tau: np.ndarray,
    segments: list[SegmentOutcome],
    bounds: list[tuple[int, int]],
) -> tuple[float | None, float | None]:
    """Max distance of T_R from the move/screw reference at each sample's reference time."""
    worst_position = worst_orientation = None
    for segment, (first, last) in zip(segments, bounds):
        if segment.reference is None or segment.type == "carry":  # its path is the object's
            continue
        worst_position = worst_position or 0.0
        worst_orientation = worst_orientation or 0.0
        for k in range(first, last + 1):
            # A segment's first and last samples are shared with its neighbours (at rest).
            if relative_poses[k] is None:  # past a verifier's first violation: not measured
                continue
            local = 0.0 if k == first else segment.reference.duration if k == last else tau[k]
            target = segment.reference.pose(local)
            position, orientation = error_norms(target, relative_poses[k])
            worst_position = max(worst_position, position)
            worst_orientation = max(worst_orientation, orientation)
    return worst_position, worst_orientation


def trajectory_metrics(
    timed: Timed, verdict: Verdict, segments: list[SegmentOutcome], compute_started: float
) -> schemas.Metrics:
    """The verifier's measurements of the returned trajectory, and the tracking errors."""
    bounds = [(s.start_index, s.end_index) for s in segments]
    max_position, max_orientation = tracking_errors(
        verdict.sample_relative_poses, timed.tau, segments, bounds
    )
    deviation = verdict.max_path_deviation
    return schemas.Metrics(
        duration=float(timed.times[-1]),
        max_position_error=max_position,
        max_orientation_error=max_orientation,
        min_obstacle_distance=None
        if verdict.min_obstacle_distance in (None, float("inf"))
        else verdict.min_obstacle_distance,
        min_arm_distance=verdict.min_arm_distance,
        min_self_distance=None
        if verdict.min_self_distance in (None, float("inf"))
        else verdict.min_self_distance,
        max_joint_limit_violation=verdict.max_joint_limit_violation,
        compute_time=time.perf_counter() - compute_started,
        max_path_deviation=None
        if deviation is None
        else schemas.PathDeviation(position=deviation[0], orientation=deviation[1]),
    )
