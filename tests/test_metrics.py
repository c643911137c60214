"""solver.metrics against hand-built inputs: relative poses displaced from a move reference
by known offsets at known reference times, so the tracking errors are those offsets; and
stand-ins for the timed trajectory and the verdict, whose figures the schema metrics carry."""

from __future__ import annotations

import math
import time
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest

import schemas
from solver.metrics import tracking_errors, trajectory_metrics
from solver.sequence import MoveReference

try:
    from solver.planner import SegmentOutcome
except ImportError:
    SegmentOutcome = None

START = pin.SE3(np.eye(3), np.array([0.3, 0.0, 0.1]))
CORNER = pin.SE3(pin.utils.rotate("z", 0.4), np.array([0.3, 0.1, 0.2]))
END = pin.SE3(pin.utils.rotate("x", -0.3) @ CORNER.rotation, np.array([0.2, 0.15, 0.2]))
FAR = pin.SE3(pin.utils.rotate("y", 2.0), np.array([5.0, -5.0, 5.0]))


def move(start: pin.SE3, *waypoints: pin.SE3) -> MoveReference:
    return MoveReference(start, list(waypoints), 0.2, 0.5, 0.2)


def segment(first: int, last: int, reference):
    """A segment outcome over samples first..last (the planner's dataclass when it imports)."""
    if SegmentOutcome is None:
        return SimpleNamespace(start_index=first, end_index=last, reference=reference)
    kind = "approach" if reference is None else "move"
    return SegmentOutcome(0, kind, first, last, True, 0.0, 0.0, reference)


def displaced(target: pin.SE3, shift=(0.0, 0.0, 0.0), angle=0.0, axis=(0.0, 0.0, 1.0)) -> pin.SE3:
    """target moved by `shift` and turned by `angle` about `axis`: errors |shift| and angle."""
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    return pin.SE3(
        target.rotation @ pin.AngleAxis(angle, axis).matrix(),
        target.translation + np.asarray(shift, dtype=float),
    )


def two_moves_after_an_approach():
    """Samples 0..2 an approach (no reference, far off), 2..6 a move START -> CORNER, 6..11
    a move CORNER -> END via a waypoint; samples shared at the segment ends.

    Returns (poses, tau, segments, offsets): offsets[k] = (position, orientation) error built
    into sample k against its reference."""
    first = move(START, CORNER)
    second = move(CORNER, pin.SE3(CORNER.rotation, np.array([0.25, 0.12, 0.25])), END)
    segments = [segment(0, 2, None), segment(2, 6, first), segment(6, 11, second)]
    poses: list[pin.SE3 | None] = [FAR, displaced(FAR, (1.0, 0, 0), 1.0)]
    tau = [0.3, 0.6]
    offsets: dict[int, tuple[float, float]] = {}

    def add(target, tau_k, shift, angle, axis=(0.0, 0.0, 1.0)):
        offsets[len(poses)] = (float(np.linalg.norm(shift)), angle)
        poses.append(displaced(target, shift, angle, axis))
        tau.append(tau_k)

    add(START, 0.0, (0.001, 0.0, 0.0), 0.002)
    for fraction, shift, angle in (
        (0.25, (0.0, 0.003, 0.004), 0.01),
        (0.5, (0.002, 0.0, 0.0), 0.07),
        (0.75, (0.0, 0.0, -0.001), 0.004),
    ):
        t = fraction * first.duration
        add(first.at(t)[0], t, shift, angle, (1.0, 1.0, 0.0))
    add(CORNER, 0.0, (0.0, 0.0, 0.002), 0.003)
    for fraction, shift, angle in (
        (0.2, (0.0, -0.002, 0.0), 0.02),
        (0.4, (0.006, 0.0, -0.008), 0.005),
        (0.6, (0.001, 0.001, 0.0), 0.03),
        (0.8, (0.0, 0.0, 0.0), 0.0),
    ):
        t = fraction * second.duration
        add(second.at(t)[0], t, shift, angle, (0.0, 1.0, -1.0))
    add(END, second.duration, (-0.004, 0.0, 0.0), 0.001)
    return poses, np.array(tau), segments, offsets


def bounds_of(segments) -> list[tuple[int, int]]:
    return [(s.start_index, s.end_index) for s in segments]


def test_tracking_errors_are_the_largest_offsets_built_in():
    """Max position and orientation errors are the largest offsets built into the samples of
    the segments with a reference (0.01 m at sample 8, 0.07 rad at sample 4)."""
    poses, tau, segments, offsets = two_moves_after_an_approach()
    position, orientation = tracking_errors(poses, tau, segments, bounds_of(segments))
    assert position == pytest.approx(0.01, abs=1e-12)
    assert orientation == pytest.approx(0.07, abs=1e-12)
    assert position == pytest.approx(max(p for p, _ in offsets.values()), abs=1e-12)
    assert orientation == pytest.approx(max(o for _, o in offsets.values()), abs=1e-12)


def test_samples_set_to_none_are_skipped():
    """With the samples holding the largest offsets unmeasured (None), the maxima are the
    largest offsets of the samples left."""
    poses, tau, segments, offsets = two_moves_after_an_approach()
    for k in (4, 8):
        poses[k] = None
        del offsets[k]
    position, orientation = tracking_errors(poses, tau, segments, bounds_of(segments))
    assert position == pytest.approx(max(p for p, _ in offsets.values()), abs=1e-12)
    assert orientation == pytest.approx(max(o for _, o in offsets.values()), abs=1e-12)
    assert (position, orientation) == (pytest.approx(0.005), pytest.approx(0.03))


def test_samples_past_the_first_unmeasured_one_are_skipped_through_the_end():
    """Every sample after 7 unmeasured: only samples 2..7 count."""
    poses, tau, segments, offsets = two_moves_after_an_approach()
    poses[8:] = [None] * (len(poses) - 8)
    position, orientation = tracking_errors(poses, tau, segments, bounds_of(segments))
    kept = [offsets[k] for k in range(2, 8)]
    assert position == pytest.approx(max(p for p, _ in kept), abs=1e-12)
    assert orientation == pytest.approx(max(o for _, o in kept), abs=1e-12)


def test_segments_without_a_reference_are_ignored():
    """The approach's samples, metres and radians off, do not count; with no segment having
    a reference both errors are None."""
    poses, tau, segments, _ = two_moves_after_an_approach()
    position, orientation = tracking_errors(poses[:3], tau[:3], segments[:1], [(0, 2)])
    assert (position, orientation) == (None, None)
    position, orientation = tracking_errors(poses, tau, segments, bounds_of(segments))
    assert position < 0.1 and orientation < 0.1
    recoveries = [segment(s.start_index, s.end_index, None) for s in segments]
    assert tracking_errors(poses, tau, recoveries, bounds_of(recoveries)) == (None, None)


def test_first_sample_is_compared_at_tau_zero_and_last_at_the_duration():
    """A segment's first sample against the reference's start and its last against its end,
    whatever tau says there (here mid-motion, where the reference is 7 cm from both)."""
    reference = move(START, CORNER)
    middle = reference.duration / 2
    steps = np.linspace(0.0, reference.duration, 5)
    poses = [displaced(START, angle=0.2, axis=(0.0, 1.0, 0.0))]
    poses += [reference.at(t)[0] for t in steps[1:-1]]
    poses.append(displaced(CORNER, (0.0, 0.03, 0.0)))
    tau = np.array([middle, *steps[1:-1], middle])
    assert np.linalg.norm(reference.at(middle)[0].translation - START.translation) > 0.06
    position, orientation = tracking_errors(poses, tau, [segment(0, 4, reference)], [(0, 4)])
    assert position == pytest.approx(0.03, abs=1e-12)
    assert orientation == pytest.approx(0.2, abs=1e-12)


def test_a_segment_of_one_sample_is_compared_at_its_start():
    """first == last: the one sample is taken at tau 0."""
    reference = move(START, CORNER)
    poses = [displaced(START, (0.0, 0.0, 0.004))]
    position, orientation = tracking_errors(
        poses, np.array([reference.duration]), [segment(0, 0, reference)], [(0, 0)]
    )
    assert position == pytest.approx(0.004, abs=1e-12)
    assert orientation == pytest.approx(0.0, abs=1e-12)


def _timed_and_verdict(min_obstacle_distance, max_path_deviation):
    poses, tau, segments, _ = two_moves_after_an_approach()
    timed = SimpleNamespace(times=np.linspace(0.0, 2.75, len(poses)), tau=tau)
    verdict = SimpleNamespace(
        sample_relative_poses=poses,
        min_obstacle_distance=min_obstacle_distance,
        min_arm_distance=0.042,
        min_self_distance=min_obstacle_distance,
        max_joint_limit_violation=0.0015,
        max_path_deviation=max_path_deviation,
    )
    return timed, verdict, segments


@pytest.mark.parametrize(
    ("verdict_distance", "metric_distance"),
    [(0.031, 0.031), (math.inf, None), (np.float64(np.inf), None), (None, None), (-0.002, -0.002)],
)
def test_trajectory_metrics_carry_the_verdict_and_the_tracking_errors(
    verdict_distance, metric_distance
):
    """Metrics: duration the last sample time, the tracking errors built in, the verdict's
    distances (an infinite or missing obstacle or self distance as None), limit violation and path
    deviation, and the time since `compute_started`."""
    timed, verdict, segments = _timed_and_verdict(verdict_distance, (0.0021, 0.013))
    before = time.perf_counter()
    metrics = trajectory_metrics(timed, verdict, segments, compute_started=before - 1.5)
    elapsed = time.perf_counter() - before
    assert isinstance(metrics, schemas.Metrics)
    assert metrics.duration == 2.75
    assert metrics.max_position_error == pytest.approx(0.01, abs=1e-12)
    assert metrics.max_orientation_error == pytest.approx(0.07, abs=1e-12)
    assert metrics.min_obstacle_distance == metric_distance
    assert metrics.min_arm_distance == 0.042
    assert metrics.min_self_distance == metric_distance  # null when self pairs are off
    assert metrics.max_joint_limit_violation == 0.0015
    assert metrics.max_path_deviation == schemas.PathDeviation(position=0.0021, orientation=0.013)
    assert 1.5 <= metrics.compute_time <= 1.5 + elapsed


def test_trajectory_metrics_without_a_path_deviation_or_a_reference():
    """No commanded path (deviation None) gives None; approach-only segments give None
    tracking errors."""
    timed, verdict, segments = _timed_and_verdict(0.05, None)
    approach = [segment(0, len(timed.times) - 1, None)]
    metrics = trajectory_metrics(timed, verdict, approach, compute_started=time.perf_counter())
    assert metrics.max_path_deviation is None
    assert metrics.max_position_error is None and metrics.max_orientation_error is None
    assert metrics.min_obstacle_distance == 0.05
