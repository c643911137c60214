"""Geometric joint path -> timed trajectory a controller can execute.

`time_optimal`: each segment of the path (a task's share, which starts and ends at rest) is
timed as one 2-arm path by TOPP-RA under every joint's velocity and acceleration limits, so
the arms stay coordinated and the relative motion keeps exactly its planned shape. Screw
segments keep their own time law (the thread rate): their path speed is capped at the planned
rate, so they slow only where a joint limit requires it. The result is sampled on one uniform grid (plus the exact end), and the limits
are verified on the samples themselves; where TOPP-RA's grid let them slip between grid
points, the segment is timed again on a denser grid with tightened limits.

`integration_timing`: the planner's own steps, point k at k * step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import toppra
import toppra.algorithm as toppra_algorithm
import toppra.constraint as toppra_constraint
from scipy.interpolate import PchipInterpolator
from toppra.interpolator import AbstractGeometricPath

from .errors import NO_DEADLINE, Deadline

toppra.setup_logging("CRITICAL")

VELOCITY_SLACK = 1e-3  # extra tightening when a retry is needed (velocity, acceleration)
ACCELERATION_SLACK = 1e-2
RETRIES = 3
MIN_SPACING = 1e-4  # rad (or m) of joint-space arc length between spline knots


@dataclass
class SegmentPath:
    """One segment's share of the geometric path."""

    points: np.ndarray  # (K, N)
    tau: np.ndarray  # (K,) the planner's reference time along it
    keep_speed: bool  # time it by tau (screw) rather than time-optimally


@dataclass
class Timed:
    times: np.ndarray  # (M,)
    positions: np.ndarray  # (M, N)
    velocities: np.ndarray
    accelerations: np.ndarray
    tau: np.ndarray  # (M,) reference time of each sample within its segment
    segment_bounds: list[tuple[int, int]]  # sample index range of each segment
    warnings: list[str] = field(default_factory=list)
    failure: str | None = None


class MonotonePath(AbstractGeometricPath):
    """The joint path through the planner's points by PCHIP: each joint moves monotonically
    between neighbouring points, so the interpolated path never leaves the range the points
    span (a cubic spline could overshoot a joint limit the points sit on)."""

    def __init__(self, s: np.ndarray, points: np.ndarray):
        self._s = s
        self._points = points
        self._splines = [PchipInterpolator(s, points, axis=0)]
        self._splines += [self._splines[0].derivative(1), self._splines[0].derivative(2)]

    def __call__(self, path_positions, order: int = 0) -> np.ndarray:
        return self._splines[order](path_positions)

    @property
    def dof(self) -> int:
        return self._points.shape[1]

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([self._s[0], self._s[-1]])

    @property
    def waypoints(self):
        return self._s, self._points


class _Piece:
    """A timed segment: evaluate q, qd, qdd and tau at local times."""

    def __init__(self, duration: float, evaluate):
        self.duration = duration
        self.evaluate = evaluate


def _arc_length(points: np.ndarray) -> np.ndarray:
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


def _distinct(key: np.ndarray, spacing: float) -> np.ndarray:
    """Indices of points at least `spacing` apart in `key` (which never decreases), the last
    point always kept: pauses and the crowded tail of a converging segment would otherwise
    make the spline ring."""
    keep = [0]
    for i in range(1, len(key)):
        if key[i] - key[keep[-1]] >= spacing:
            keep.append(i)
    if keep[-1] != len(key) - 1:
        if len(keep) > 1 and key[-1] - key[keep[-1]] < spacing:
            keep[-1] = len(key) - 1
        else:
            keep.append(len(key) - 1)
    return np.array(keep) if key[-1] - key[0] > 0 else np.array([0])


def _rest_piece(q: np.ndarray, tau: float) -> _Piece:
    n = q.size
    return _Piece(0.0, lambda t: (np.tile(q, (len(t), 1)), np.zeros((len(t), n)), np.zeros((len(t), n)), np.full(len(t), tau)))


def _toppra_piece(segment: SegmentPath, velocity: np.ndarray, acceleration: np.ndarray, grid: int,
                  monotone: bool = False) -> _Piece | None:
    """TOPP-RA over the segment's path. A keep-speed segment is parameterised by its own
    reference time and carries a virtual joint s (ds/ds = 1) whose velocity limit caps the
    path speed at the planned rate: the segment keeps its time law wherever the joints allow
    and slows only where they do not."""
    n = segment.points.shape[1]
    if segment.keep_speed:
        key = segment.tau - segment.tau[0]
        keep = _distinct(key, 1e-9)
    else:
        key = _arc_length(segment.points)
        keep = _distinct(key, MIN_SPACING)
    if keep.size < 2:
        return _rest_piece(segment.points[-1], segment.tau[-1])
    span = float(key[keep][-1] - key[keep][0])
    s = (key[keep] - key[keep][0]) / span
    points = segment.points[keep]
    if segment.keep_speed:
        points = np.column_stack([points, s])
        velocity = np.append(velocity, (1.0 + 1e-9) / span)
        acceleration = np.append(acceleration, 1e12)
    # A C2 cubic spline gives TOPP-RA smooth path accelerations; the monotone interpolant
    # is the fallback where the spline would overshoot a limit the points sit on.
    path = MonotonePath(s, points) if monotone else toppra.SplineInterpolator(s, points)
    constraints = [
        toppra_constraint.JointVelocityConstraint(np.column_stack([-velocity, velocity])),
        toppra_constraint.JointAccelerationConstraint(np.column_stack([-acceleration, acceleration])),
    ]
    gridpoints = np.unique(np.concatenate([np.linspace(0.0, 1.0, grid), s[:: max(1, len(s) // grid)]]))
    instance = toppra_algorithm.TOPPRA(constraints, path, gridpoints=gridpoints, parametrizer="ParametrizeConstAccel")
    trajectory = instance.compute_trajectory(0.0, 0.0)
    if trajectory is None:
        return None
    tau = segment.tau[keep]

    def evaluate(t: np.ndarray):
        t = np.clip(t, 0.0, trajectory.duration)
        # The path parameter at each time, to map samples back to reference time.
        path_s, _, _ = trajectory._eval_params(t)
        return trajectory(t, 0)[:, :n], trajectory(t, 1)[:, :n], trajectory(t, 2)[:, :n], np.interp(path_s, s, tau)

    return _Piece(float(trajectory.duration), evaluate)


def _stretched(piece: _Piece, factor: float) -> _Piece:
    def evaluate(t: np.ndarray):
        q, qd, qdd, tau = piece.evaluate(t / factor)
        return q, qd / factor, qdd / factor**2, tau

    return _Piece(piece.duration * factor, evaluate)


def _worst_ratios(piece: _Piece, velocity: np.ndarray, acceleration: np.ndarray, period: float) -> tuple[float, float]:
    """Worst |qd|/limit and |qdd|/limit on a probe ten times denser than the samples, with a
    0.1% margin for what can lie between probe points."""
    t = np.linspace(0.0, piece.duration, max(2, int(math.ceil(piece.duration / period * 10)) + 1))
    _, qd, qdd, _ = piece.evaluate(t)
    margin = 1.0 + 1e-3
    return float((np.abs(qd) / velocity).max()) * margin, float((np.abs(qdd) / acceleration).max()) * margin


def _inset(segment: SegmentPath, lower: np.ndarray, upper: np.ndarray, inset: float) -> SegmentPath:
    if inset == 0.0:
        return segment
    points = np.clip(segment.points, lower + inset, upper - inset)
    return SegmentPath(points, segment.tau, segment.keep_speed)


def _leaves_range(piece: _Piece, lower: np.ndarray, upper: np.ndarray, period: float) -> bool:
    t = np.linspace(0.0, piece.duration, max(2, int(math.ceil(piece.duration / period * 10)) + 1))
    q = piece.evaluate(t)[0]
    return bool(np.any(q > upper) or np.any(q < lower))


def time_optimal(segments: list[SegmentPath], labels: list[str], velocity: np.ndarray, acceleration: np.ndarray,
                 period: float, limits_lower: np.ndarray, limits_upper: np.ndarray, deadline: Deadline = NO_DEADLINE) -> Timed:
    """The interpolated path of each segment must stay within the joint limits (widened to
    that segment's own points where a pinv path, or a start, is already outside)."""
    pieces: list[_Piece] = []
    warnings: list[str] = []
    for segment, label in zip(segments, labels):
        deadline.check()
        lower = np.minimum(limits_lower, segment.points.min(axis=0))
        upper = np.maximum(limits_upper, segment.points.max(axis=0))
        # The C2 spline first; where it would overshoot a limit the points sit on, the same
        # spline through points drawn in from the limit by a hair (up to 1e-3 rad); the
        # monotone interpolant last.
        attempts = [(False, inset) for inset in (0.0, 1e-5, 1e-4, 1e-3)] + [(True, 0.0)]
        for monotone, inset in attempts:
            piece = _time_segment(_inset(segment, lower, upper, inset), label, velocity, acceleration, period, monotone)
            if piece is None or not _leaves_range(piece, lower, upper, period):
                break
        if piece is None:
            return Timed(*(np.zeros((0,)),) * 5, segment_bounds=[], warnings=warnings,
                         failure=f"{label}: the path cannot be timed within the joint limits (TOPP-RA found no parameterisation)")
        planned = float(segment.tau[-1] - segment.tau[0])
        if segment.keep_speed and piece.duration > 1.01 * planned:
            warnings.append(f"{label}: {piece.duration:.3g} s instead of the planned {planned:.3g} s, "
                            "slowed where the joint limits require it")
        pieces.append(piece)
    return _sample(pieces, velocity.size, period, warnings)


def _time_segment(segment: SegmentPath, label: str, velocity: np.ndarray, acceleration: np.ndarray, period: float,
                  monotone: bool) -> _Piece | None:
    """TOPP-RA, then verified on a dense probe: where the limits slipped between its grid
    points, tightened and densified (a few times), and what is left stretched away."""
    grid = int(np.clip(2 * len(segment.points), 200, 2000))
    v_limit, a_limit = velocity.copy(), acceleration.copy()
    piece = None
    for _ in range(RETRIES + 1):
        piece = _toppra_piece(segment, v_limit, a_limit, grid, monotone)
        if piece is None:
            return None
        v_ratio, a_ratio = _worst_ratios(piece, velocity, acceleration, period)
        if v_ratio <= 1.0 and a_ratio <= 1.0:
            break
        # Limits slipped between TOPP-RA's grid points: tighten by the overshoot, densify.
        v_limit = v_limit / max(v_ratio, 1.0) * (1.0 - VELOCITY_SLACK)
        a_limit = a_limit / max(a_ratio, 1.0) * (1.0 - ACCELERATION_SLACK)
        grid = min(2 * grid, 8000)
    else:
        # What is left (a fraction of a percent) goes by stretching time uniformly:
        # velocities scale by 1/k and accelerations by 1/k^2, so the limits hold exactly.
        piece = _stretched(piece, max(v_ratio, math.sqrt(a_ratio)) * (1.0 + 1e-9))
    return piece


def _sample(pieces: list[_Piece], n: int, period: float, warnings: list[str]) -> Timed:
    """All pieces on one uniform grid (plus the exact end)."""
    starts = np.concatenate([[0.0], np.cumsum([p.duration for p in pieces])])
    total = float(starts[-1])
    times = np.arange(0.0, total, period)
    if times.size > 1 and total - times[-1] < 0.5 * period:
        times = times[:-1]  # no sliver of an interval at the end: the last is 0.5 to 1.5 periods
    times = np.append(times, total) if total > 0.0 else np.zeros(1)
    count = len(times)
    positions, velocities, accelerations = np.zeros((count, n)), np.zeros((count, n)), np.zeros((count, n))
    tau = np.zeros(count)
    bounds = []
    for k, piece in enumerate(pieces):
        last = k == len(pieces) - 1
        # Samples in [start, end) belong to this piece; the last piece takes the end too.
        mask = (times >= starts[k] - 1e-12) & ((times < starts[k + 1] - 1e-12) | last)
        if np.any(mask):
            q, qd, qdd, tk = piece.evaluate(times[mask] - starts[k])
            positions[mask], velocities[mask], accelerations[mask], tau[mask] = q, qd, qdd, tk
        first = int(np.searchsorted(times, starts[k] - 1e-12, side="left"))
        end = int(np.searchsorted(times, starts[k + 1] - 1e-12, side="left"))
        bounds.append((min(first, count - 1), min(end, count - 1)))
    velocities[0] = velocities[-1] = 0.0  # at rest (TOPP-RA ends at zero path speed)
    # Reported accelerations are the mean acceleration around each sample, the central
    # difference of the exact velocities: consistent with the samples a controller
    # interpolates (TOPP-RA's bang-bang switches fall between samples), and never above the
    # limit, being means of accelerations within it.
    if count >= 3:
        accelerations[1:-1] = (velocities[2:] - velocities[:-2]) / (times[2:] - times[:-2])[:, None]
        accelerations[0] = (velocities[1] - velocities[0]) / (times[1] - times[0])
        accelerations[-1] = (velocities[-1] - velocities[-2]) / (times[-1] - times[-2])
    return Timed(times, positions, velocities, accelerations, tau, bounds, warnings)


def integration_timing(path: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Point k at k * step; velocities and accelerations by central differences, zero at
    both ends."""
    times = np.arange(len(path)) * step
    velocities = np.zeros_like(path)
    accelerations = np.zeros_like(path)
    if len(path) >= 3:
        velocities[1:-1] = (path[2:] - path[:-2]) / (2 * step)
        accelerations[1:-1] = (path[2:] - 2 * path[1:-1] + path[:-2]) / step**2
    return times, velocities, accelerations
