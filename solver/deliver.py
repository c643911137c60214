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

import schemas

from .clearance import Clearance
from .errors import NO_DEADLINE, Deadline, Failure, InvalidInput
from .jacobians import KinematicState
from .planner import ApproachSpec, CarrySpec, MoveSpec, PathOutcome, SegmentOutcome, TaskSpec
from .sequence import MoveReference
from .timing import (
    Limits,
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
    CommandedCarry,
    CommandedGoal,
    CommandedMove,
    CommandedScrew,
    PathTolerance,
    Verdict,
    Verifier,
    rotation_angles,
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


def commanded_path(spec: TaskSpec, start: KinematicState):
    """A task's commanded relative path, from the request and where the task starts (the
    returned sample it starts on, which the task before was checked to end on, at its goal
    within the convergence tolerances); a carry's also holds the object's world path."""
    relative = start.relative_pose.copy()
    if isinstance(spec, ApproachSpec):
        return CommandedGoal(spec.target)
    if isinstance(spec, MoveSpec):
        return CommandedMove(relative, list(spec.waypoints))
    if isinstance(spec, CarrySpec):
        carried = start.tool_poses[0] * spec.offset
        return CommandedCarry(relative, spec.offset, carried, list(spec.waypoints))
    return CommandedScrew(relative, spec.axis, spec.point, spec.pitch, spec.turns)


def _on_path_prefix(
    workcell: Workcell,
    clearance: Clearance,
    points: np.ndarray,
    commanded,
    tolerance: PathTolerance,
    deadline: Deadline,
) -> tuple[int, str | None]:
    """The index of the last point of a failed segment before its first point in collision
    or off the commanded path (an approach's way is free): the part worth timing; and what
    collided, if that is where it stops."""
    count, collided = len(points), None
    R, p = np.empty((count, 3, 3)), np.empty((count, 3))
    R1, p1 = np.empty((count, 3, 3)), np.empty((count, 3))
    for k, q in enumerate(points):
        if k % 256 == 0:
            deadline.check()
        T1, T2 = workcell.tool_poses(q)
        minima = clearance.collision_distances()  # the link placements just computed
        hit = next(((i, d) for i, d in enumerate(minima) if d is not None and d < 0.0), None)
        if hit is not None:
            count = k
            collided = clearance.collision_detail(*hit)
            break
        T = T1.actInv(T2)
        R[k], p[k] = T.rotation, T.translation
        R1[k], p1[k] = T1.rotation, T1.translation
    if count == 0:
        return 0, collided
    if isinstance(commanded, CommandedGoal):
        return count - 1, collided
    tool = (R1[:count], p1[:count])
    position, orientation = commanded.deviation(R[:count], p[:count], tolerance, deadline, tool)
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
    """Time each segment, sample, verify; cut to the checked prefix while a promise breaks."""
    delivery = _Delivery(request, workcell, clearance, specs, outcome, max_points, deadline)
    if not delivery.segments:  # failed before any task: the start, at rest
        delivery.at_start(outcome.path[0])
        return delivery.delivered()
    delivery.keep_the_planners_prefix()
    if not delivery.integration:
        delivery.time_segments()
    delivery.sample_and_check()
    delivery.cut_to_what_holds()
    return delivery.delivered()


class _Delivery:
    """The segments on their way out: their paths, their timed pieces, the samples and the
    verifier's verdict on them, and the failure that ends the plan (if any)."""

    def __init__(self, request, workcell, clearance, specs, outcome, max_points, deadline):
        timing = request.timing
        self.workcell, self.clearance, self.deadline = workcell, clearance, deadline
        self.period, self.max_points = timing.sample_period, max_points
        self.tolerance = PathTolerance(
            request.tolerances.path.position, request.tolerances.path.orientation
        )
        self.integration = timing.parameterization == "integration"
        self.velocity = workcell.velocity_limit * timing.velocity_scale
        self.acceleration = workcell.acceleration_limit * timing.acceleration_scale
        self.limits = Limits(self.velocity, self.acceleration, workcell.jerk_limit)
        self.verifier = Verifier(
            workcell,
            clearance,
            self.tolerance,
            (request.tolerances.position, request.tolerances.orientation),
            hard_position_limits=request.mode == "hqp",
            velocity_limit=None if self.integration else self.velocity,
            acceleration_limit=None if self.integration else self.acceleration,
            jerk_limit=None if self.integration else workcell.jerk_limit,
        )
        self.segments = [replace(s) for s in outcome.segments]
        self.commanded = {
            s.task: commanded_path(
                specs[s.task], KinematicState(workcell, outcome.path[s.start_index])
            )
            for s in self.segments
            if s.task >= 0
        }
        self.paths = [
            self._segment_path(request, specs, outcome, s, workcell) for s in self.segments
        ]
        self.complete = [True] * len(self.segments)
        self.failure = outcome.failure
        self.verifier_failed = False  # the failure is one the returned samples themselves show
        self.warnings: list[str] = []
        self.pieces: list = []

    @staticmethod
    def _segment_path(
        request, specs, outcome: PathOutcome, segment: SegmentOutcome, workcell: Workcell
    ) -> SegmentPath:
        tau = outcome.tau[segment.start_index : segment.end_index + 1].copy()
        tau[0] = 0.0  # the first point closes the previous segment
        points = outcome.path[segment.start_index : segment.end_index + 1]
        paced = segment.task >= 0 and (
            segment.type == "approach" or request.tasks[segment.task].keep_speed
        )  # an approach's speeds cap it; the others' are kept where keep_speed asks
        pace = None
        if paced and segment.reference is not None:  # at the task's own speeds
            pace = segment.reference.cruise_position(tau) * segment.speed
        elif paced:  # an approach: the relative motion's own steps
            pace = _pace(workcell, specs[segment.task], points)
        return SegmentPath(points, tau, pace, _rests(segment.reference, tau))

    def at_start(self, q0: np.ndarray) -> None:
        self.timed = _sampled(
            [rest_piece(q0, 0.0, 0)], self.workcell.dof, self.period, 1, self.deadline
        )
        self.bounds: list[tuple[int, int]] = []
        timed = self.timed
        self.verdict = self.verifier.check(
            timed.times, timed.positions, timed.velocities, timed.accelerations, [], self.deadline
        )

    def keep_the_planners_prefix(self) -> None:
        """The planner stopped in the last segment: keep what is clear and on the path."""
        if self.failure is None:
            return
        self.complete[-1] = False
        last = self.segments[-1]
        if last.task < 0:
            return
        keep, collided = _on_path_prefix(
            self.workcell,
            self.clearance,
            self.paths[-1].points,
            self.commanded[last.task],
            self.tolerance,
            self.deadline,
        )
        self.paths[-1] = _truncated(self.paths[-1], keep)
        if collided:  # the plan stops earlier than the planner did: at a collision
            detail = f"{_label(last)}: {collided} (then {self.failure.detail})"
            self.failure = Failure("collision", last.task, detail)
            self.verifier_failed = True

    def _time_one(self, path: SegmentPath):
        """The path timed to end at rest (a single point: a rest); None where TOPP-RA finds
        no parameterisation."""
        if len(path.points) == 1:
            return rest_piece(path.points[0], path.tau[0], 0)
        return time_segment(
            path,
            self.limits,
            self.period,
            self.workcell.lower,
            self.workcell.upper,
            self.deadline,
        )

    def time_segments(self) -> None:
        for k, path in enumerate(self.paths):
            piece = self._time_one(path)
            if piece is None:  # a segment TOPP-RA cannot time: the plan stops before it
                self.failure = self.failure or Failure(
                    "timing",
                    self.segments[k].task,
                    f"{_label(self.segments[k])}: the path cannot be timed within the joint "
                    "limits (TOPP-RA found no parameterisation)",
                )
                self._stop_in(k, 0)
                self.pieces.append(rest_piece(self.paths[k].points[0], 0.0, 0))
                break
            self.pieces.append(piece)

    def _stop_in(self, k: int, keep: int) -> None:
        """The plan stops in segment k, after its point `keep`: what follows is dropped."""
        self.paths[k] = _truncated(self.paths[k], keep)
        del self.paths[k + 1 :], self.segments[k + 1 :], self.complete[k + 1 :]
        self.complete[k] = False

    def sample_and_check(self) -> None:
        if self.integration:
            self.timed, self.bounds = _integration(self.paths, self.period)
        else:
            self.timed = _sampled(
                self.pieces, self.workcell.dof, self.period, self.max_points, self.deadline
            )
            self.bounds = self.timed.segment_bounds
        checked = [
            CheckedSegment(s.task, first, end, self.commanded.get(s.task), done)
            for s, (first, end), done in zip(self.segments, self.bounds, self.complete)
        ]
        timed = self.timed
        self.verdict = self.verifier.check(
            timed.times,
            timed.positions,
            timed.velocities,
            timed.accelerations,
            checked,
            self.deadline,
        )

    def cut_to_what_holds(self) -> None:
        """Cut the segment a violation is in before it, backing off further while the
        verifier still objects; at worst, stop where that segment starts."""
        backoff = 1
        for _ in range(CUT_ATTEMPTS + 1):
            violation = self.verdict.violation
            if violation is None:
                return
            k = violation.segment
            self._blame(violation)
            if k == len(self.segments) - 1 and len(self.paths[k].points) == 1:
                return  # already stopped where the task starts
            self._stop_in(k, max(self._index_before(k, violation.time) - backoff, 0))
            backoff *= 4
            if not self.integration:
                piece = self._time_one(self.paths[k])
                if piece is None:
                    self._stop_in(k, 0)
                self.pieces = self.pieces[:k] + [
                    piece or rest_piece(self.paths[k].points[0], 0.0, 0)
                ]
            self.sample_and_check()
        if self.verdict.violation is not None:  # nothing of the segment holds: stop at its start
            k = self.verdict.violation.segment
            self._stop_in(k, 0)
            self.pieces = self.pieces[:k] + [rest_piece(self.paths[k].points[0], 0.0, 0)]
            self.sample_and_check()

    def _blame(self, violation) -> None:
        """The first thing the returned samples break is why they stop."""
        if self.verifier_failed:
            return
        segment = self.segments[violation.segment]
        then = f" (then {self.failure.detail})" if self.failure else ""
        detail = f"{_label(segment)}: {violation.detail}{then}"
        self.failure = Failure(violation.kind, segment.task, detail)
        self.verifier_failed = True

    def _index_before(self, k: int, time: float) -> int:
        """The planner point of segment k at (or just before) a time of the samples."""
        first = self.bounds[k][0]
        if self.integration:
            after = np.searchsorted(self.timed.times[first:], time, side="right")
            return max(int(after) - 1, 0)
        return self.pieces[k].index_at(time - self.timed.times[first])

    def delivered(self) -> Delivered:
        if self.integration:
            self.warnings.append(
                "parameterization 'integration': the planner's own steps, a debugging view; the "
                "velocity and acceleration limits and rest at task ends are not promised (the "
                "path, limits and clearances are checked)"
            )
        else:
            for path, piece, segment in zip(self.paths, self.pieces, self.segments):
                if segment.type == "approach":
                    continue  # its speeds are a cap, not a promise
                warning = slowdown_warning(path, piece, _label(segment))
                if warning:
                    self.warnings.append(warning)
        for segment, (first, end), done in zip(self.segments, self.bounds, self.complete):
            segment.start_index, segment.end_index = first, end
            if not done:
                segment.converged = False
        if self.failure is not None:
            self.failure.time = float(self.timed.times[-1])
        self.timed.segment_bounds = self.bounds
        return Delivered(self.timed, self.verdict, self.failure, self.segments, self.warnings)


def _truncated(path: SegmentPath, last: int) -> SegmentPath:
    return path.part(0, last)


def _pace(workcell: Workcell, spec: TaskSpec, points: np.ndarray) -> np.ndarray:
    """An approach's pace: the time each point is reached at the task's speeds (s), the
    running sum over the path's steps of the larger of T_R's translation over linear_speed
    and its rotation angle over angular_speed (a reference's own, where there is one, is its
    cruise position: `MoveReference.cruise_position`)."""
    R, p = np.empty((len(points), 3, 3)), np.empty((len(points), 3))
    for k, q in enumerate(points):
        T1, T2 = workcell.tool_poses(q)
        T = T1.actInv(T2)
        R[k], p[k] = T.rotation, T.translation
    moved = np.linalg.norm(np.diff(p, axis=0), axis=1)
    turned = rotation_angles(np.einsum("kji,kjl->kil", R[:-1], R[1:]))
    steps = np.maximum(moved / spec.linear_speed, turned / spec.angular_speed)
    return np.concatenate([[0.0], np.cumsum(steps)])


def _rests(reference, tau: np.ndarray) -> tuple[int, ...]:
    """The points where a move's reference stands at an interior waypoint: the last point
    whose reference time is the waypoint's (the planner lands each step on it)."""
    if not isinstance(reference, MoveReference):
        return ()
    rests = []
    for leg in reference.legs[:-1]:
        at = np.flatnonzero(np.abs(tau - (leg.t0 + leg.duration)) <= 1e-9)
        if at.size:
            rests.append(int(at[-1]))
    return tuple(rests)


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
