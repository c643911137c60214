"""The planner's joint path -> the trajectory returned: timed, verified, and where something
does not hold, cut to its checked prefix and brought to rest.

Each segment is timed on its own (it starts and ends at rest), all are sampled, and the
verifier reads the samples. A violation in segment k (or a planner failure there) keeps
segments 0..k-1 whole and segment k up to the last planner point before the trouble, timed
again to end at rest; the cut backs off further while the verifier still objects. What is
returned never leaves the commanded path.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin

import schemas

from .clearance import Clearance
from .errors import NO_DEADLINE, Deadline, Failure, InvalidInput
from .jacobians import KinematicState
from .planner import ApproachSpec, MoveSpec, PathOutcome, SegmentOutcome, TaskSpec
from .timing import (
    SegmentPath,
    Timed,
    TooManyPoints,
    integration_timing,
    rest_piece,
    sample,
    slowdown_warning,
    time_segment,
)
from .verify import (
    CheckedSegment,
    CommandedGoal,
    CommandedMove,
    CommandedScrew,
    PathTolerance,
    Verdict,
    Verifier,
)
from .workcell import Workcell

CUT_ATTEMPTS = 6


@dataclass
class Delivered:
    timed: Timed
    verdict: Verdict
    failure: Failure | None
    segments: list[SegmentOutcome]
    warnings: list[str] = field(default_factory=list)


def commanded_path(spec: TaskSpec, start: pin.SE3):
    """A task's commanded relative path, from the request and where the task starts (the
    relative pose of the returned sample it starts on, which the task before was checked to
    end on, at its goal within the convergence tolerances)."""
    if isinstance(spec, ApproachSpec):
        return CommandedGoal(spec.target)
    if isinstance(spec, MoveSpec):
        return CommandedMove(start, list(spec.waypoints))
    return CommandedScrew(start, spec.axis, spec.point, spec.pitch, spec.turns)


def _on_path_prefix(
    workcell: Workcell,
    clearance: Clearance,
    points: np.ndarray,
    commanded,
    tolerance: PathTolerance,
    deadline: Deadline,
) -> int:
    """The index of the last point of a failed segment before its first point in collision
    or off the commanded path (an approach's way is free): the part worth timing; and what
    collided, if that is where it stops."""
    count, collided = len(points), None
    R, p = np.empty((count, 3, 3)), np.empty((count, 3))
    for k, q in enumerate(points):
        if k % 256 == 0:
            deadline.check()
        T1, T2 = workcell.tool_poses(q)
        obstacle, arm = clearance.minimum_distances()  # the link placements just computed
        if arm < 0.0 or (obstacle is not None and obstacle < 0.0):
            count = k
            collided = (
                f"arm distance {arm:.3g} m" if arm < 0.0 else f"obstacle distance {obstacle:.3g} m"
            )
            break
        T = T1.actInv(T2)
        R[k], p[k] = T.rotation, T.translation
    if count == 0:
        return 0, collided
    if isinstance(commanded, CommandedGoal):
        return count - 1, collided
    position, orientation = commanded.deviation(R[:count], p[:count], tolerance, deadline)
    off = np.flatnonzero((position > tolerance.position) | (orientation > tolerance.orientation))
    return (count - 1, collided) if not off.size else (max(int(off[0]) - 1, 0), None)


def _label(segment: SegmentOutcome) -> str:
    return f"task {segment.task} ({segment.type})" if segment.task >= 0 else "recovery"


def deliver(
    request: schemas.PlanRequest,
    workcell: Workcell,
    clearance: Clearance,
    specs: list[TaskSpec],
    outcome: PathOutcome,
    max_points: int,
    deadline: Deadline = NO_DEADLINE,
) -> Delivered:
    timing = request.timing
    tolerance = PathTolerance(request.tolerances.path.position, request.tolerances.path.orientation)
    integration = timing.parameterization == "integration"
    velocity = workcell.velocity_limit * timing.velocity_scale
    acceleration = workcell.acceleration_limit * timing.acceleration_scale
    verifier = Verifier(
        workcell,
        clearance,
        tolerance,
        (request.tolerances.position, request.tolerances.orientation),
        hard_position_limits=request.mode == "hqp",
        velocity_limit=None if integration else velocity,
        acceleration_limit=None if integration else acceleration,
    )
    segments = [replace(s) for s in outcome.segments]
    commanded = {
        s.task: commanded_path(
            specs[s.task],
            KinematicState(workcell, outcome.path[s.start_index]).relative_pose.copy(),
        )
        for s in segments
        if s.task >= 0
    }
    paths = []
    for segment in segments:
        tau = outcome.tau[segment.start_index : segment.end_index + 1].copy()
        tau[0] = 0.0  # the first point closes the previous segment
        keep_speed = (
            segment.task >= 0
            and request.tasks[segment.task].keep_speed
            and segment.type != "approach"
        )
        paths.append(
            SegmentPath(outcome.path[segment.start_index : segment.end_index + 1], tau, keep_speed)
        )
    complete = [True] * len(segments)
    failure = outcome.failure
    verifier_failed = False  # the failure is one the returned samples themselves show
    if failure is not None:  # the planner stopped in the last segment: keep what is on the path
        complete[-1] = False
        last = segments[-1]
        if last.task >= 0:
            keep, collided = _on_path_prefix(
                workcell, clearance, paths[-1].points, commanded[last.task], tolerance, deadline
            )
            paths[-1] = _truncated(paths[-1], keep)
            if collided:  # the plan stops earlier than the planner did: at a collision
                failure = Failure(
                    "collision", last.task, f"{_label(last)}: {collided} (then {failure.detail})"
                )
                verifier_failed = True

    def checked() -> list[CheckedSegment]:
        return [
            CheckedSegment(s.task, first, end, commanded[s.task] if s.task >= 0 else None, done)
            for s, (first, end), done in zip(segments, bounds, complete)
        ]

    def time_one(path: SegmentPath):
        """The path timed to end at rest; None where TOPP-RA finds no parameterisation."""
        if len(path.points) == 1:
            return None
        return time_segment(
            path,
            velocity,
            acceleration,
            timing.sample_period,
            workcell.lower,
            workcell.upper,
            deadline,
        )

    def stop_in(k: int, keep: int) -> None:
        """The plan stops in segment k, after its point `keep`: what follows is dropped."""
        paths[k] = _truncated(paths[k], keep)
        del paths[k + 1 :], segments[k + 1 :], complete[k + 1 :]
        complete[k] = False

    def sampled() -> tuple[Timed, list[tuple[int, int]]]:
        if integration:
            return _integration(paths, timing.sample_period)
        timed = _sampled(pieces, workcell.dof, timing.sample_period, max_points, deadline)
        return timed, timed.segment_bounds

    def check():
        return verifier.check(
            timed.times, timed.positions, timed.velocities, timed.accelerations, checked(), deadline
        )

    warnings: list[str] = []
    pieces: list = []
    if integration:
        warnings.append(
            "parameterization 'integration': the planner's own steps, a debugging view; the "
            "velocity and "
            "acceleration limits and rest at task ends are not promised (the path, limits and "
            "clearances are checked)"
        )
    else:
        for k, path in enumerate(paths):
            piece = (
                time_one(path)
                if len(path.points) > 1
                else rest_piece(path.points[0], path.tau[0], 0)
            )
            if piece is None:  # a segment TOPP-RA cannot time: the plan stops before it
                failure = failure or Failure(
                    "timing",
                    segments[k].task,
                    f"{_label(segments[k])}: the path cannot be timed within the joint limits "
                    "(TOPP-RA found no parameterisation)",
                )
                stop_in(k, 0)
                pieces.append(rest_piece(paths[k].points[0], 0.0, 0))
                break
            pieces.append(piece)
    timed, bounds = sampled()
    verdict = check()
    backoff = 1
    for _ in range(CUT_ATTEMPTS + 1):
        violation = verdict.violation
        if violation is None:
            break
        k = violation.segment
        if not verifier_failed:  # the first thing the returned samples break is why they stop
            then = f" (then {failure.detail})" if failure else ""
            failure = Failure(
                violation.kind, segments[k].task, f"{_label(segments[k])}: {violation.detail}{then}"
            )
            verifier_failed = True
        if k == len(segments) - 1 and len(paths[k].points) == 1:
            break  # already stopped where the task starts
        # Cut segment k before the violation; drop what follows.
        first = bounds[k][0]
        if integration:
            index = max(
                int(np.searchsorted(timed.times[first:], violation.time, side="right")) - 1, 0
            )
        else:
            index = pieces[k].index_at(violation.time - timed.times[first])
        stop_in(k, max(index - backoff, 0))
        backoff *= 4
        if not integration:
            piece = time_one(paths[k])
            if piece is None:
                stop_in(k, 0)
            pieces = pieces[:k] + [piece or rest_piece(paths[k].points[0], 0.0, 0)]
        timed, bounds = sampled()
        verdict = check()
    if verdict.violation is not None:  # nothing of the failing segment holds: stop where it starts
        k = verdict.violation.segment
        stop_in(k, 0)
        pieces = pieces[:k] + [rest_piece(paths[k].points[0], 0.0, 0)]
        timed, bounds = sampled()
        verdict = check()
    if not integration:
        for path, piece, segment in zip(paths, pieces, segments):
            warning = slowdown_warning(path, piece, _label(segment))
            if warning:
                warnings.append(warning)
    for segment, (first, end), done in zip(segments, bounds, complete):
        segment.start_index, segment.end_index = first, end
        if not done:
            segment.converged = False
    if failure is not None:
        failure.time = float(timed.times[-1])
    timed.segment_bounds = bounds
    return Delivered(timed, verdict, failure, segments, warnings)


def _truncated(path: SegmentPath, last: int) -> SegmentPath:
    return SegmentPath(path.points[: last + 1], path.tau[: last + 1], path.keep_speed)


def _sampled(pieces, dof: int, period: float, max_points: int, deadline: Deadline) -> Timed:
    try:
        return sample(pieces, dof, period, max_points, deadline)
    except TooManyPoints as error:
        raise InvalidInput(
            ("timing", "sample_period"), f"{error}: use a longer sample_period or larger scales"
        ) from None


def _integration(paths: list[SegmentPath], step: float) -> tuple[Timed, list[tuple[int, int]]]:
    """The planner's own steps, one sample each (segments share their boundary points)."""
    points = [paths[0].points[:1]] + [p.points[1:] for p in paths]
    taus = [paths[0].tau[:1]] + [p.tau[1:] for p in paths]
    bounds, first = [], 0
    for p in paths:
        bounds.append((first, first + len(p.points) - 1))
        first += len(p.points) - 1
    path = np.vstack(points)
    times, velocities, accelerations = integration_timing(path, step)
    return Timed(times, path, velocities, accelerations, np.concatenate(taus), bounds), bounds
