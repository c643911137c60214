"""Geometric joint path -> timed trajectory a controller can execute.

`time_segment`: each segment of the path (a task's share, which starts and ends at rest) is
timed as one 2-arm path by TOPP-RA (solver/topp.py, compiled) under every joint's velocity and
acceleration limits, so
the arms stay coordinated and the relative motion keeps exactly its planned shape. Every
segment is parameterised by its joint-space arc length, so the timed motion can only go
where the path goes. A keep-speed segment (a screw's thread rate) also carries the
planner's reference time as a virtual coordinate whose rate is capped at 1: the path speed
never exceeds the planned rate, and where the reference stood still while the joints
moved, the joints' own limits set the pace. The limits are verified on a probe ten times
denser than the samples; where TOPP-RA's grid let them slip between grid points, the
segment is timed again on a denser grid with tightened limits.

`sample`: every segment on its own uniform grid with its exact end, so each task ends on a
sample at rest. `integration_timing`: the planner's own steps, point k at k * step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from scipy.interpolate import PchipInterpolator

from .errors import NO_DEADLINE, Deadline
from .topp import Parameterization, time_optimal

VELOCITY_SLACK = 1e-3  # extra tightening when a retry is needed (velocity, acceleration)
ACCELERATION_SLACK = 1e-2
RETRIES = 3
PROBE_MARGIN = 1.0 + 1e-3  # for what can lie between the probe's points
MIN_SPACING = 1e-4  # rad (or m) of joint-space arc length between spline knots


@dataclass
class SegmentPath:
    """One segment's share of the geometric path."""

    points: np.ndarray  # (K, N)
    tau: np.ndarray  # (K,) the planner's reference time along it
    keep_speed: bool  # time it by tau (screw) rather than time-optimally
    rests: tuple[int, ...] = ()  # interior points where the reference stops (a move's waypoints)

    def legs(self) -> list[SegmentPath]:
        """The path cut at its rests, each leg from rest to rest."""
        ends = [0, *(k for k in self.rests if 0 < k < len(self.points) - 1), len(self.points) - 1]
        return [
            SegmentPath(self.points[a : b + 1], self.tau[a : b + 1], self.keep_speed)
            for a, b in zip(ends[:-1], ends[1:])
        ]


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


class SplinePath:
    """The joint path through the planner's points as a C2 cubic spline (not-a-knot ends, as
    scipy's CubicSpline), so TOPP-RA sees smooth path accelerations; `path(s, order)` for
    order 0, 1, 2. Held as piecewise cubics in scipy's PPoly layout (c: 4 x pieces x coords,
    highest power first), built and evaluated by compiled kernels."""

    def __init__(self, s: np.ndarray, points: np.ndarray):
        self.knots, self.points = s, points
        self.coefficients = self._interpolant(s, points)

    @staticmethod
    def _interpolant(s: np.ndarray, points: np.ndarray) -> np.ndarray:
        return _not_a_knot_spline(s, np.ascontiguousarray(points, dtype=np.float64))

    def __call__(self, path_positions, order: int = 0) -> np.ndarray:
        return _evaluate_cubics(
            self.coefficients, self.knots, np.asarray(path_positions, dtype=np.float64), order
        )

    def within(self, lower: np.ndarray, upper: np.ndarray) -> bool:
        """Whether the first len(lower) coordinates stay within [lower, upper] all along the
        path, exactly (`_cubics_within`)."""
        return _cubics_within(self.coefficients, np.diff(self.knots), lower, upper)


@njit(cache=True)
def _not_a_knot_spline(x, y):
    """The C2 cubic spline through (x_i, y_i) with not-a-knot ends (two points: the line;
    three: the parabola), as PPoly coefficients (4, n - 1, coords): the knot slopes m solve
    the tridiagonal system of C2 continuity, eliminated in order (the pivots stay positive
    for increasing x)."""
    n, d = y.shape
    dx = np.diff(x)
    slope = np.empty((n - 1, d))
    for i in range(n - 1):
        slope[i] = (y[i + 1] - y[i]) / dx[i]
    m = np.empty((n, d))
    if n == 2:
        m[0], m[1] = slope[0], slope[0]
    elif n == 3:  # one parabola: its slopes at the three knots
        curvature = (slope[1] - slope[0]) / (x[2] - x[0])
        m[0] = slope[0] - curvature * dx[0]
        m[1] = slope[0] + curvature * dx[0]
        m[2] = slope[1] + curvature * dx[1]
    else:
        lower, diagonal, upper = np.empty(n), np.empty(n), np.empty(n)
        rhs = np.empty((n, d))
        span = x[2] - x[0]
        diagonal[0], upper[0] = dx[1], span
        rhs[0] = ((dx[0] + 2.0 * span) * dx[1] * slope[0] + dx[0] ** 2 * slope[1]) / span
        for i in range(1, n - 1):
            lower[i], diagonal[i], upper[i] = dx[i], 2.0 * (dx[i - 1] + dx[i]), dx[i - 1]
            rhs[i] = 3.0 * (dx[i] * slope[i - 1] + dx[i - 1] * slope[i])
        span = x[n - 1] - x[n - 3]
        lower[n - 1], diagonal[n - 1] = span, dx[n - 3]
        rhs[n - 1] = (
            dx[n - 2] ** 2 * slope[n - 3] + (2.0 * span + dx[n - 2]) * dx[n - 3] * slope[n - 2]
        ) / span
        for i in range(1, n):  # forward elimination
            factor = lower[i] / diagonal[i - 1]
            diagonal[i] -= factor * upper[i - 1]
            rhs[i] -= factor * rhs[i - 1]
        m[n - 1] = rhs[n - 1] / diagonal[n - 1]
        for i in range(n - 2, -1, -1):
            m[i] = (rhs[i] - upper[i] * m[i + 1]) / diagonal[i]
    c = np.empty((4, n - 1, d))
    for i in range(n - 1):
        h = dx[i]
        for j in range(d):
            t = (m[i, j] + m[i + 1, j] - 2.0 * slope[i, j]) / h
            c[0, i, j] = t / h
            c[1, i, j] = (slope[i, j] - m[i, j]) / h - t
            c[2, i, j] = m[i, j]
            c[3, i, j] = y[i, j]
    return c


@njit(cache=True)
def _evaluate_cubics(c, knots, at, order):
    """The piecewise cubics c (PPoly layout) or their first or second derivative at `at`
    (the end pieces extend beyond the knots)."""
    pieces, d = c.shape[1], c.shape[2]
    out = np.empty((at.size, d))
    for k in range(at.size):
        i = min(max(np.searchsorted(knots, at[k], side="right") - 1, 0), pieces - 1)
        x = at[k] - knots[i]
        for j in range(d):
            c0, c1, c2, c3 = c[0, i, j], c[1, i, j], c[2, i, j], c[3, i, j]
            if order == 0:
                out[k, j] = ((c0 * x + c1) * x + c2) * x + c3
            elif order == 1:
                out[k, j] = (3.0 * c0 * x + 2.0 * c1) * x + c2
            else:
                out[k, j] = 6.0 * c0 * x + 2.0 * c1
    return out


@njit(cache=True)
def _cubics_within(c, widths, lower, upper):
    """Whether each cubic piece c0 x^3 + c1 x^2 + c2 x + c3 (x in [0, width]) of the first
    len(lower) coordinates stays within [lower, upper]: its extremes are at its ends or where
    its derivative 3 c0 x^2 + 2 c1 x + c2 vanishes (roots by the stable quadratic formula)."""
    candidates = np.empty(4)
    for i in range(widths.size):
        h = widths[i]
        for j in range(lower.size):
            c0, c1, c2, c3 = c[0, i, j], c[1, i, j], c[2, i, j], c[3, i, j]
            a, b, d = 3.0 * c0, 2.0 * c1, c2
            candidates[0], candidates[1], count = 0.0, h, 2
            discriminant = b * b - 4.0 * a * d
            if discriminant >= 0.0:
                q = -0.5 * (b + math.copysign(math.sqrt(discriminant), b))
                for root in (q / a if a != 0.0 else -1.0, d / q if q != 0.0 else -1.0):
                    if 0.0 < root < h:
                        candidates[count] = root
                        count += 1
            for k in range(count):
                x = candidates[k]
                value = ((c0 * x + c1) * x + c2) * x + c3
                if not lower[j] <= value <= upper[j]:  # NaN too
                    return False
    return True


class MonotonePath(SplinePath):
    """The joint path through the planner's points by PCHIP: each joint moves monotonically
    between neighbouring points, so the interpolated path never leaves the range the points
    span (a cubic spline could overshoot a joint limit the points sit on)."""

    @staticmethod
    def _interpolant(s: np.ndarray, points: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(PchipInterpolator(s, points, axis=0).c)


class TooManyPoints(ValueError):
    """The timed trajectory would have more samples than a request may return."""

    def __init__(self, count: int, duration: float, limit: int):
        super().__init__(
            f"the timed trajectory lasts {duration:.4g} s: {count} samples; the limit is {limit}"
        )
        self.count, self.duration, self.limit = count, duration, limit


class _TimedPiece:
    """A timed segment: evaluate q, qd, qdd and tau at local times; `rates(t)`: qd and qdd
    alone; `index_at(t)` is the last planner point of the segment reached by time t."""

    def __init__(self, duration: float, evaluate, index_at=None, rates=None):
        self.duration = duration
        self.evaluate = evaluate
        self.index_at = index_at or (lambda t: 0)
        self.rates = rates or (lambda t: evaluate(t)[1:3])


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


def rest_piece(q: np.ndarray, tau: float, index: int) -> _TimedPiece:
    n = q.size
    return _TimedPiece(
        0.0,
        lambda t: (
            np.tile(q, (len(t), 1)),
            np.zeros((len(t), n)),
            np.zeros((len(t), n)),
            np.full(len(t), tau),
        ),
        lambda t: index,
    )


def _time_optimal(
    path: SplinePath, s: np.ndarray, velocity, acceleration, grid: int, deadline: Deadline
) -> Parameterization | None:
    """TOPP-RA on `path` (rest to rest) under the joints' velocity and acceleration boxes, on
    `grid` points plus a share of the path's own; None where it finds no parameterisation."""
    gridpoints = np.unique(
        np.concatenate([np.linspace(0.0, 1.0, grid), s[:: max(1, len(s) // grid)]])
    )
    deadline.check()
    first, second = path(gridpoints, 1), path(gridpoints, 2)
    if not (np.all(np.isfinite(first)) and np.all(np.isfinite(second))):
        return None  # a path whose derivatives overflow cannot be timed
    return time_optimal(gridpoints, first, second, velocity, acceleration)


@dataclass(frozen=True)
class _ArcPath:
    """A segment's path parameterised by its joint-space arc length s in [0, 1]: the planner
    points kept (indices `keep`), their reference times, and the interpolant through them. A
    keep-speed segment carries the reference time tau(s) as a virtual last coordinate."""

    dof: int  # the joints (the virtual coordinate excluded)
    keep: np.ndarray
    s: np.ndarray
    tau: np.ndarray
    path: SplinePath
    keep_speed: bool


def _arc_path(segment: SegmentPath, monotone: bool) -> _ArcPath | None:
    """The segment's arc-length path; None when it does not move (a rest)."""
    key = _arc_length(segment.points)
    keep = _distinct(key, MIN_SPACING)
    if keep.size < 2:
        return None
    span = float(key[keep][-1] - key[keep][0])
    s = (key[keep] - key[keep][0]) / span
    points = segment.points[keep]
    tau = segment.tau[keep]
    if segment.keep_speed:
        points = np.column_stack([points, tau - tau[0]])
    # A C2 cubic spline gives TOPP-RA smooth path accelerations; the monotone interpolant
    # is the fallback where the spline would overshoot a limit the points sit on.
    path = MonotonePath(s, points) if monotone else SplinePath(s, points)
    return _ArcPath(segment.points.shape[1], keep, s, tau, path, segment.keep_speed)


def _topp_piece(
    arc: _ArcPath,
    velocity: np.ndarray,
    acceleration: np.ndarray,
    grid: int,
    deadline: Deadline = NO_DEADLINE,
) -> _TimedPiece | None:
    """TOPP-RA over the arc-length path. The keep-speed coordinate has a rate limit of 1: the
    path speed never exceeds the planned rate, and stretches where tau stood still (a
    reference held at a limit while the joints moved) are paced by the joints."""
    n, keep, s, tau, path = arc.dof, arc.keep, arc.s, arc.tau, arc.path
    if arc.keep_speed:
        velocity = np.append(velocity, 1.0 + 1e-9)
        acceleration = np.append(acceleration, 1e12)
    trajectory = _time_optimal(path, s, velocity, acceleration, grid, deadline)
    if trajectory is None:
        return None

    def rates(t: np.ndarray, with_positions: bool = False):
        t = np.clip(t, 0.0, trajectory.duration)
        path_s, path_speed, path_acceleration = trajectory.state(t)
        first = path(path_s, 1)[:, :n]
        qd = first * path_speed[:, None]
        qdd = path(path_s, 2)[:, :n] * (path_speed**2)[:, None] + first * path_acceleration[:, None]
        return (qd, qdd, path_s) if with_positions else (qd, qdd)

    def evaluate(t: np.ndarray):
        qd, qdd, path_s = rates(t, with_positions=True)
        # The path parameter at each time maps samples back to reference time.
        return path(path_s, 0)[:, :n], qd, qdd, np.interp(path_s, s, tau)

    def index_at(t: float) -> int:
        path_s = trajectory.state(np.array([min(max(t, 0.0), trajectory.duration)]))[0][0]
        return int(keep[max(int(np.searchsorted(s, path_s, side="right")) - 1, 0)])

    return _TimedPiece(float(trajectory.duration), evaluate, index_at, rates)


def _stretched(piece: _TimedPiece, factor: float) -> _TimedPiece:
    def evaluate(t: np.ndarray):
        q, qd, qdd, tau = piece.evaluate(t / factor)
        return q, qd / factor, qdd / factor**2, tau

    return _TimedPiece(piece.duration * factor, evaluate, lambda t: piece.index_at(t / factor))


def _worst_ratios(
    piece: _TimedPiece, velocity: np.ndarray, acceleration: np.ndarray, period: float
) -> tuple[float, float]:
    """Worst |qd|/limit and |qdd|/limit on a probe ten times denser than the samples, with a
    0.1% margin for what can lie between probe points."""
    t = np.linspace(0.0, piece.duration, max(2, int(math.ceil(piece.duration / period * 10)) + 1))
    qd, qdd = piece.rates(t)
    margin = PROBE_MARGIN
    return float((np.abs(qd) / velocity).max()) * margin, float(
        (np.abs(qdd) / acceleration).max()
    ) * margin


def _inset(segment: SegmentPath, lower: np.ndarray, upper: np.ndarray, inset: float) -> SegmentPath:
    """The points drawn in from the limits they sit on, the two ends (at rest, where the
    task starts and ends) kept."""
    if inset == 0.0:
        return segment
    points = np.clip(segment.points, lower + inset, upper - inset)
    points[0], points[-1] = segment.points[0], segment.points[-1]
    return SegmentPath(points, segment.tau, segment.keep_speed)


def time_segment(
    segment: SegmentPath,
    velocity: np.ndarray,
    acceleration: np.ndarray,
    period: float,
    limits_lower: np.ndarray,
    limits_upper: np.ndarray,
    deadline: Deadline = NO_DEADLINE,
) -> _TimedPiece | None:
    """One segment timed, or None when TOPP-RA finds no parameterisation: each leg between
    the rests on its own (a spline through a waypoint's corner would bend it, and its path
    accelerations would slow the whole segment), the legs then run one after another."""
    legs = segment.legs()
    pieces = []
    for leg in legs:
        piece = _time_leg(leg, velocity, acceleration, period, limits_lower, limits_upper, deadline)
        if piece is None:
            return None
        pieces.append(piece)
    if len(pieces) == 1:
        return pieces[0]
    return _in_sequence(pieces, [len(leg.points) - 1 for leg in legs])


def _in_sequence(pieces: list[_TimedPiece], lengths: list[int]) -> _TimedPiece:
    """Pieces one after another as one piece (each starts where the last ended, at rest);
    `lengths`: the planner points each one spans (its index_at counts from its own start)."""
    starts = np.concatenate([[0.0], np.cumsum([p.duration for p in pieces])])
    offsets = np.concatenate([[0], np.cumsum(lengths)])

    def which(t: np.ndarray) -> np.ndarray:
        return np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(pieces) - 1)

    def evaluate(t: np.ndarray):
        t = np.asarray(t, dtype=float)
        leg = which(t)
        whole: list[np.ndarray] = []
        for k in np.unique(leg):
            mask = leg == k
            part = pieces[k].evaluate(t[mask] - starts[k])
            if not whole:
                whole = [np.empty((t.size, *p.shape[1:])) for p in part]
            for into, values in zip(whole, part):
                into[mask] = values
        return tuple(whole)

    def index_at(t: float) -> int:
        k = int(which(np.array([t]))[0])
        return int(offsets[k]) + pieces[k].index_at(t - starts[k])

    return _TimedPiece(float(starts[-1]), evaluate, index_at)


def _time_leg(
    segment: SegmentPath,
    velocity: np.ndarray,
    acceleration: np.ndarray,
    period: float,
    limits_lower: np.ndarray,
    limits_upper: np.ndarray,
    deadline: Deadline,
) -> _TimedPiece | None:
    """One leg timed. The interpolated path must stay within the joint limits (widened to
    the leg's own points where a pinv path, or a start, is already outside): the C2 spline
    first; where it would overshoot a limit the points sit on, the same spline through points
    drawn in from the limit by a hair (up to 1e-3 rad); the monotone interpolant last."""
    if len(segment.points) == 1:
        return rest_piece(segment.points[0], segment.tau[0], 0)
    lower = np.minimum(limits_lower, segment.points.min(axis=0))
    upper = np.maximum(limits_upper, segment.points.max(axis=0))
    arc = None
    for monotone, inset in [(False, inset) for inset in (0.0, 1e-5, 1e-4, 1e-3)] + [(True, 0.0)]:
        deadline.check()
        arc = _arc_path(_inset(segment, lower, upper, inset), monotone)
        if arc is None:
            return rest_piece(segment.points[-1], segment.tau[-1], len(segment.points) - 1)
        if arc.path.within(lower, upper):  # the monotone path always is
            break
    assert arc is not None
    return _verified_timing(arc, len(segment.points), velocity, acceleration, period, deadline)


def slowdown_warning(segment: SegmentPath, piece: _TimedPiece, label: str) -> str | None:
    planned = float(segment.tau[-1] - segment.tau[0])
    if segment.keep_speed and piece.duration > 1.01 * planned:
        return (
            f"{label}: {piece.duration:.3g} s instead of the planned {planned:.3g} s, "
            "slowed where the joint limits require it"
        )
    return None


def _verified_timing(
    arc: _ArcPath,
    point_count: int,
    velocity: np.ndarray,
    acceleration: np.ndarray,
    period: float,
    deadline: Deadline,
) -> _TimedPiece | None:
    """TOPP-RA, then verified on a dense probe: where the limits slipped between its grid
    points, tightened and densified (a few times), and what is left stretched away."""
    grid = int(np.clip(2 * point_count, 200, 2000))
    # TOPP-RA saturates the limits at its grid points: from the start, leave the room the
    # probe's margin and the slack would take on a retry, so most legs are timed once.
    v_limit = velocity * ((1.0 - VELOCITY_SLACK) / PROBE_MARGIN)
    a_limit = acceleration * ((1.0 - ACCELERATION_SLACK) / PROBE_MARGIN)
    piece = None
    for _ in range(RETRIES + 1):
        deadline.check()
        piece = _topp_piece(arc, v_limit, a_limit, grid, deadline)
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
        assert piece is not None  # the loop ran at least once
        piece = _stretched(piece, max(v_ratio, math.sqrt(a_ratio)) * (1.0 + 1e-9))
    return piece


def _segment_times(duration: float, period: float) -> np.ndarray:
    """0, period, 2 period, ... and the exact end, the last interval 0.5 to 1.5 periods."""
    if duration <= 0.0:
        return np.zeros(1)
    times = np.arange(0.0, duration, period)
    if times.size > 1 and duration - times[-1] < 0.5 * period:
        times = times[:-1]
    return np.append(times, duration)


def sample_count(pieces: list[_TimedPiece], period: float) -> int:
    return 1 + sum(len(_segment_times(p.duration, period)) - 1 for p in pieces)


def sample(
    pieces: list[_TimedPiece],
    n: int,
    period: float,
    max_points: int | None = None,
    deadline: Deadline = NO_DEADLINE,
) -> Timed:
    """Every piece on its own uniform grid with its exact end: each segment starts and ends
    on a sample (at rest), and consecutive segments share that sample."""
    count = sample_count(pieces, period)
    total = float(sum(p.duration for p in pieces))
    if max_points is not None and count > max_points:
        raise TooManyPoints(count, total, max_points)
    time_parts: list[np.ndarray] = [np.zeros(1)]
    position_parts: list[np.ndarray] = []
    velocity_parts: list[np.ndarray] = []
    tau_parts: list[np.ndarray] = []
    bounds = []
    start, first = 0.0, 0
    for k, piece in enumerate(pieces):
        deadline.check()
        local = _segment_times(piece.duration, period)
        q, qd, _, tk = piece.evaluate(local)
        qd[0] = qd[-1] = 0.0  # at rest (TOPP-RA starts and ends at zero path speed)
        skip = 0 if k == 0 else 1  # the first sample is the previous segment's last
        position_parts.append(q[skip:])
        velocity_parts.append(qd[skip:])
        tau_parts.append(tk[skip:])
        time_parts.append(start + local[1:])
        bounds.append((first, first + len(local) - 1))
        first += len(local) - 1
        start += piece.duration
    times = np.concatenate(time_parts)
    positions, velocities = np.vstack(position_parts), np.vstack(velocity_parts)
    tau = np.concatenate(tau_parts)
    accelerations = np.zeros_like(velocities)
    # Reported accelerations are the mean acceleration around each sample, the central
    # difference of the exact velocities: consistent with the samples a controller
    # interpolates (TOPP-RA's bang-bang switches fall between samples), and never above the
    # limit, being means of accelerations within it.
    if len(times) >= 3:
        accelerations[1:-1] = (velocities[2:] - velocities[:-2]) / (times[2:] - times[:-2])[:, None]
    if len(times) >= 2:
        accelerations[0] = (velocities[1] - velocities[0]) / (times[1] - times[0])
        accelerations[-1] = (velocities[-1] - velocities[-2]) / (times[-1] - times[-2])
    return Timed(times, positions, velocities, accelerations, tau, bounds)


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
