"""Geometric joint path -> timed trajectory a controller can execute.

`time_segment`: each segment of the path (a task's share, which starts and ends at rest) is
timed as one 2-arm path by TOPP-RA (solver/topp.py, compiled) under every joint's velocity
and acceleration limits, so the arms stay coordinated and the relative motion keeps exactly
its planned shape. Every segment is parameterised by its joint-space arc length, so the
timed motion can only go where the path goes. A paced segment (a move or screw that keeps
its speeds, an approach capped by them) also carries its pace, the time each point is
reached at the asked relative speeds, as a virtual coordinate whose rate is capped at 1:
the relative motion never runs faster than asked, and where the pace stands still while
the joints move, the joints' own limits set it.

TOPP-RA's path acceleration is bang-bang. Its s(t) is averaged over a moving window
(`SmoothedLaw`): the motion stays on the path, its acceleration becomes continuous and
starts and ends at zero, and its jerk is bounded by the window, which is at least two
sample periods (so the controller's quintic between samples follows it) and wider where the
jerk limits need. The limits are verified on the controller's reading of the samples
(solver/quintic.py: the quintic at 1 kHz); where they slip at a sharp bend of the path,
TOPP-RA runs again with the path speed capped there, and what is left is stretched in time.

`sample`: every leg (a segment, or a move's stretch between waypoints) on its own uniform
grid with its exact end, so each task and waypoint ends on a sample at rest.
`integration_timing`: the planner's own steps, point k at k * step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from .errors import NO_DEADLINE, Deadline
from .quintic import worst_rates
from .topp import Parameterization, time_optimal

VELOCITY_SLACK = 1e-3  # extra tightening when a retry is needed (velocity, acceleration)
ACCELERATION_SLACK = 1e-2
PROBE_MARGIN = 1.0 + 1e-3  # for what can lie between the probe's points
MIN_SPACING = 1e-4  # rad (or m) of joint-space arc length between spline knots
READING_WINDOW = 2.0  # sample periods: the narrowest window the controller's quintic follows
WINDOW_TRIES = 4  # widenings of the window for the jerk limits
WINDOW_BISECTIONS = 5
LOCAL_TRIES = 8  # rounds of TOPP-RA with the path speed capped where a limit slipped
LOCAL_ONLY = 2  # rounds before the boxes are tightened too
STRETCH_TRIES = 6
MAX_REFINED_SAMPLES = 200_000  # a leg longer than this many periods is not refined


@dataclass
class SegmentPath:
    """One segment's share of the geometric path."""

    points: np.ndarray  # (K, N)
    tau: np.ndarray  # (K,) the planner's reference time along it
    # (K,) s: the time each point is reached at the asked relative speeds (a virtual
    # coordinate whose rate is capped at 1); None: timed as fast as the limits allow.
    pace: np.ndarray | None = None
    rests: tuple[int, ...] = ()  # interior points where the reference stops (a move's waypoints)

    def legs(self) -> list[SegmentPath]:
        """The path cut at its rests, each leg from rest to rest."""
        ends = [0, *(k for k in self.rests if 0 < k < len(self.points) - 1), len(self.points) - 1]
        return [self.part(a, b) for a, b in zip(ends[:-1], ends[1:])]

    def part(self, first: int, last: int) -> SegmentPath:
        """Points first..last (both included), the rests between them renumbered."""
        pace = None if self.pace is None else self.pace[first : last + 1]
        rests = tuple(k - first for k in self.rests if first < k < last)
        return SegmentPath(self.points[first : last + 1], self.tau[first : last + 1], pace, rests)


@dataclass(frozen=True)
class Limits:
    """The joints' rate limits the timing keeps (rad/s, rad/s^2, rad/s^3 or m/...; jerk inf
    where a joint has none)."""

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    @property
    def has_jerk(self) -> bool:
        return bool(np.isfinite(self.jerk).any())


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
    order 0 to 3. Held as piecewise cubics in scipy's PPoly layout (c: 4 x pieces x coords,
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
    return _hermite_cubics(y, dx, slope, m)


@njit(cache=True)
def _hermite_cubics(y, dx, slope, m):
    """The cubic Hermite pieces through the points y with knot slopes m, as PPoly
    coefficients (4, n - 1, coords), in scipy's CubicHermiteSpline's operations."""
    n, d = y.shape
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
def _pchip(x, y):
    """The monotone cubic (PCHIP, Fritsch-Carlson) through (x_i, y_i), as PPoly coefficients
    (4, n - 1, coords): scipy's PchipInterpolator, operation for operation (the test
    oracle). A knot's slope is 0 where the secants on either side differ in sign or one is
    flat, else their weighted harmonic mean; each end's is the one-sided three-point
    estimate, kept within the shape (Moler's pchiptx); two points give the line."""
    n, d = y.shape
    dx = np.diff(x)
    slope = np.empty((n - 1, d))
    for i in range(n - 1):
        slope[i] = (y[i + 1] - y[i]) / dx[i]
    m = np.zeros((n, d))
    if n == 2:
        m[0], m[1] = slope[0], slope[0]
        return _hermite_cubics(y, dx, slope, m)
    for i in range(1, n - 1):
        w1, w2 = 2 * dx[i] + dx[i - 1], dx[i] + 2 * dx[i - 1]
        for j in range(d):
            before, after = slope[i - 1, j], slope[i, j]
            if before == 0 or after == 0 or not np.sign(before) == np.sign(after):  # NaN too
                continue
            m[i, j] = 1.0 / ((w1 / before + w2 / after) / (w1 + w2))
    for j in range(d):
        m[0, j] = _pchip_end(dx[0], dx[1], slope[0, j], slope[1, j])
        m[n - 1, j] = _pchip_end(dx[n - 2], dx[n - 3], slope[n - 2, j], slope[n - 3, j])
    return _hermite_cubics(y, dx, slope, m)


@njit(cache=True)
def _pchip_end(h0, h1, m0, m1):
    """An end knot's PCHIP slope from its two nearest secants (scipy's _edge_case)."""
    d = ((2 * h0 + h1) * m0 - h0 * m1) / (h0 + h1)
    if not np.sign(d) == np.sign(m0):
        return 0.0
    if not np.sign(m0) == np.sign(m1) and abs(d) > 3.0 * abs(m0):
        return 3.0 * m0
    return d


@njit(cache=True)
def _evaluate_cubics(c, knots, at, order):
    """The piecewise cubics c (PPoly layout) or their first, second or third derivative at
    `at` (the end pieces extend beyond the knots)."""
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
            elif order == 2:
                out[k, j] = 6.0 * c0 * x + 2.0 * c1
            else:
                out[k, j] = 6.0 * c0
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
        return _pchip(s, np.ascontiguousarray(points, dtype=np.float64))


class TooManyPoints(ValueError):
    """The timed trajectory would have more samples than a request may return."""

    def __init__(self, count: int, duration: float, limit: int):
        super().__init__(
            f"the timed trajectory lasts {duration:.4g} s: {count} samples; the limit is {limit}"
        )
        self.count, self.duration, self.limit = count, duration, limit


class _TimedPiece:
    """A timed segment: `evaluate(t)` gives q, qd, qdd and tau at local times, `rates(t)` qd,
    qdd and the jerk; `index_at(t)` is the last planner point of the segment reached by time
    t; `legs` the durations of its legs (each rest to rest, each sampled on its own grid)."""

    def __init__(self, duration: float, evaluate, index_at=None, rates=None, legs=None):
        self.duration = duration
        self.evaluate = evaluate
        self.index_at = index_at or (lambda t: 0)
        self.rates = rates or _no_rates(evaluate)
        self.legs: list[float] = [duration] if legs is None else legs


def _no_rates(evaluate):
    def rates(t: np.ndarray):
        _, qd, qdd, _ = evaluate(t)
        return qd, qdd, np.zeros_like(qd)

    return rates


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


def _gridpoints(s: np.ndarray, grid: int) -> np.ndarray:
    """`grid` uniform points on [0, 1] plus a share of the path's own knots."""
    return np.unique(np.concatenate([np.linspace(0.0, 1.0, grid), s[:: max(1, len(s) // grid)]]))


def _time_optimal(
    path: SplinePath,
    s: np.ndarray,
    velocity,
    acceleration,
    grid: int,
    deadline: Deadline,
    x_cap: np.ndarray | None = None,
) -> Parameterization | None:
    """TOPP-RA on `path` (rest to rest) under the joints' velocity and acceleration boxes, on
    `_gridpoints`, with x_cap (sdot^2 at each gridpoint) where given; None where it finds no
    parameterisation."""
    gridpoints = _gridpoints(s, grid)
    deadline.check()
    first, second = path(gridpoints, 1), path(gridpoints, 2)
    if not (np.all(np.isfinite(first)) and np.all(np.isfinite(second))):
        return None  # a path whose derivatives overflow cannot be timed
    return time_optimal(gridpoints, first, second, velocity, acceleration, x_cap=x_cap)


class SmoothedLaw:
    """TOPP-RA's s(t) averaged over a moving window of `width` s:
    s_w(t) = (1/w) * integral of s over [t - w, t], with s = s(0) before the start and
    s(T) after the end. Its derivatives are differences of TOPP-RA's own: s_w' = (s(t) -
    s(t - w)) / w, s_w'' = (sdot(t) - sdot(t - w)) / w, s_w''' = (sddot(t) - sddot(t - w)) / w.
    So the motion stays on the path, the path acceleration is continuous and zero at both
    ends (TOPP-RA's path speed is zero there), the path jerk is bounded by the spread of
    sddot within a window over w, and the duration grows by w."""

    def __init__(self, law: Parameterization, width: float):
        self.law, self.width = law, width
        dt = np.diff(law.ts)
        s, speed, u = law.ss[:-1], law.velocities[:-1], law.us
        self.integrals = np.concatenate(
            [[0.0], np.cumsum(dt * (s + dt * (speed / 2.0 + dt * u / 6.0)))]
        )
        self.duration = law.duration + width

    def _raw(self, t: np.ndarray):
        """TOPP-RA's (integral of s from 0 to t, s, sdot, sddot) at t, anywhere on the line."""
        law, end = self.law, self.law.duration
        inside = np.clip(t, 0.0, end)
        index = np.clip(np.searchsorted(law.ts, inside, side="right") - 1, 0, len(law.us) - 1)
        dt = inside - law.ts[index]
        s0, speed0, u = law.ss[index], law.velocities[index], law.us[index]
        s = np.clip(s0 + dt * (speed0 + 0.5 * dt * u), law.ss[0], law.ss[-1])
        integral = self.integrals[index] + dt * (s0 + dt * (speed0 / 2.0 + dt * u / 6.0))
        integral = np.where(t > end, self.integrals[-1] + (t - end) * law.ss[-1], integral)
        integral = np.where(t < 0.0, t * law.ss[0], integral)
        moving = (t >= 0.0) & (t < end)
        speed = np.where(moving, np.maximum(speed0 + dt * u, 0.0), 0.0)
        return integral, s, speed, np.where(moving, u, 0.0)

    def state(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(s, sdot, sddot, sdddot) at times t (clipped to [0, duration])."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        w, law = self.width, self.law
        later, earlier = self._raw(t), self._raw(t - w)
        s = np.clip((later[0] - earlier[0]) / w, law.ss[0], law.ss[-1])
        return (
            s,
            (later[1] - earlier[1]) / w,
            (later[2] - earlier[2]) / w,
            (later[3] - earlier[3]) / w,
        )


@dataclass(frozen=True)
class _ArcPath:
    """A segment's path parameterised by its joint-space arc length s in [0, 1]: the planner
    points kept (indices `keep`), their reference times, and the interpolant through them. A
    paced segment carries its pace (SegmentPath.pace) as a virtual last coordinate."""

    dof: int  # the joints (the virtual coordinate excluded)
    keep: np.ndarray
    s: np.ndarray
    tau: np.ndarray
    path: SplinePath
    paced: bool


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
    paced = segment.pace is not None
    if segment.pace is not None:
        pace = segment.pace[keep]
        points = np.column_stack([points, pace - pace[0]])
    # A C2 cubic spline gives TOPP-RA smooth path accelerations; the monotone interpolant
    # is the fallback where the spline would overshoot a limit the points sit on.
    path = MonotonePath(s, points) if monotone else SplinePath(s, points)
    return _ArcPath(segment.points.shape[1], keep, s, tau, path, paced)


def _topp_law(
    arc: _ArcPath,
    velocity: np.ndarray,
    acceleration: np.ndarray,
    grid: int,
    deadline: Deadline,
    x_cap: np.ndarray | None = None,
) -> Parameterization | None:
    """TOPP-RA over the arc-length path. The pace coordinate has a rate limit of 1: the
    relative motion never exceeds the asked speeds, and stretches where the pace stands
    still (the relative pose held while the joints move) are paced by the joints."""
    if arc.paced:
        velocity = np.append(velocity, 1.0 + 1e-9)
        acceleration = np.append(acceleration, 1e12)
    return _time_optimal(arc.path, arc.s, velocity, acceleration, grid, deadline, x_cap)


def _smoothed_piece(arc: _ArcPath, law: Parameterization, window: float) -> _TimedPiece:
    """The joints along the path under TOPP-RA's law averaged over `window` s."""
    n, keep, s, tau, path = arc.dof, arc.keep, arc.s, arc.tau, arc.path
    smoothed = SmoothedLaw(law, window)

    def rates(t: np.ndarray, with_positions: bool = False):
        path_s, speed, acceleration, jerk = smoothed.state(t)
        first, second = path(path_s, 1)[:, :n], path(path_s, 2)[:, :n]
        third = path(path_s, 3)[:, :n]
        speed_, acceleration_ = speed[:, None], acceleration[:, None]
        qd = first * speed_
        qdd = second * speed_**2 + first * acceleration_
        qddd = third * speed_**3 + 3.0 * second * (speed_ * acceleration_) + first * jerk[:, None]
        return (qd, qdd, qddd, path_s) if with_positions else (qd, qdd, qddd)

    def evaluate(t: np.ndarray):
        qd, qdd, _, path_s = rates(t, with_positions=True)
        # The path parameter at each time maps samples back to reference time.
        return path(path_s, 0)[:, :n], qd, qdd, np.interp(path_s, s, tau)

    def index_at(t: float) -> int:
        path_s = smoothed.state(np.array([t]))[0][0]
        return int(keep[max(int(np.searchsorted(s, path_s, side="right")) - 1, 0)])

    return _TimedPiece(float(smoothed.duration), evaluate, index_at, rates)


def _stretched(piece: _TimedPiece, factor: float) -> _TimedPiece:
    """The piece slowed uniformly: velocities scale by 1/k, accelerations 1/k^2, jerks 1/k^3."""

    def evaluate(t: np.ndarray):
        q, qd, qdd, tau = piece.evaluate(t / factor)
        return q, qd / factor, qdd / factor**2, tau

    def rates(t: np.ndarray):
        qd, qdd, qddd = piece.rates(t / factor)
        return qd / factor, qdd / factor**2, qddd / factor**3

    return _TimedPiece(
        piece.duration * factor, evaluate, lambda t: piece.index_at(t / factor), rates
    )


def _excess(piece: _TimedPiece, limits: Limits, period: float):
    """(worst ratios, spots): the worst |qd|, |qdd| and |jerk| over their limits (jerk 0
    without limits) on the controller's reading of the piece's samples (the quintic at
    1 kHz, solver/quintic.py), with a 0.1% margin; and where they fail, as (from, to,
    slowdown) time spans: the factor the motion must slow by there (velocities scale by it,
    accelerations by its square, jerks by its cube)."""
    if piece.duration > MAX_REFINED_SAMPLES * period:
        # Longer than any answer may be (sampling refuses it: TooManyPoints); not refined.
        return np.zeros(3), []
    times = _segment_times(piece.duration, period)
    q, qd, qdd, _ = _sampled_state(piece, times, period)
    reading = worst_rates(times, q, qd, qdd, limits.velocity, limits.acceleration, limits.jerk)
    ratios = np.array(reading.worst()) * PROBE_MARGIN
    if ratios.max() <= 1.0:
        return ratios, []
    per_interval = reading.intervals * PROBE_MARGIN
    slowdown = np.maximum.reduce(
        [per_interval[:, 0], np.sqrt(per_interval[:, 1]), np.cbrt(per_interval[:, 2])]
    )
    spots = [(times[i], times[i + 1], slowdown[i]) for i in np.flatnonzero(slowdown > 1.0)]
    return ratios, spots


def _inset(segment: SegmentPath, lower: np.ndarray, upper: np.ndarray, inset: float) -> SegmentPath:
    """The points drawn in from the limits they sit on, the two ends (at rest, where the
    task starts and ends) kept."""
    if inset == 0.0:
        return segment
    points = np.clip(segment.points, lower + inset, upper - inset)
    points[0], points[-1] = segment.points[0], segment.points[-1]
    return SegmentPath(points, segment.tau, segment.pace)


def time_segment(
    segment: SegmentPath,
    limits: Limits,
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
        piece = _time_leg(leg, limits, period, limits_lower, limits_upper, deadline)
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

    def joined(part_of):
        def at(t: np.ndarray):
            t = np.asarray(t, dtype=float)
            leg = which(t)
            whole: list[np.ndarray] = []
            for k in np.unique(leg):
                mask = leg == k
                part = part_of(pieces[k])(t[mask] - starts[k])
                if not whole:
                    whole = [np.empty((t.size, *p.shape[1:])) for p in part]
                for into, values in zip(whole, part):
                    into[mask] = values
            return tuple(whole)

        return at

    def index_at(t: float) -> int:
        k = int(which(np.array([t]))[0])
        return int(offsets[k]) + pieces[k].index_at(t - starts[k])

    legs = [duration for piece in pieces for duration in piece.legs]
    return _TimedPiece(
        float(starts[-1]),
        joined(lambda p: p.evaluate),
        index_at,
        joined(lambda p: p.rates),
        legs,
    )


def _time_leg(
    segment: SegmentPath,
    limits: Limits,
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
    return _verified_timing(arc, len(segment.points), limits, period, deadline)


def slowdown_warning(segment: SegmentPath, piece: _TimedPiece, label: str) -> str | None:
    """Where the joints' limits made a paced segment slower than its asked speeds (its
    mean speed 5% or more below them)."""
    if segment.pace is None:
        return None
    planned = float(segment.pace[-1] - segment.pace[0])
    if planned > 0.0 and piece.duration > planned / 0.95:
        return (
            f"{label}: {piece.duration:.3g} s instead of the {planned:.3g} s its speeds ask "
            "for, slowed where the joint limits require it"
        )
    return None


def _windowed(arc, v_limit, a_limit, grid, limits: Limits, period: float, deadline: Deadline):
    """TOPP-RA under (v_limit, a_limit), smoothed over the narrowest window that keeps the
    jerk limits where the jumps of its path acceleration are what breaks them: (law,
    window, piece, ratios, spots), or None where TOPP-RA finds no parameterisation."""
    deadline.check()
    law = _topp_law(arc, v_limit, a_limit, grid, deadline)
    if law is None:
        return None
    window = READING_WINDOW * period
    piece = _smoothed_piece(arc, law, window)
    ratios, spots = _excess(piece, limits, period)
    narrow = window  # the widest window known to break the jerk limits
    for _ in range(WINDOW_TRIES):
        if ratios[2] <= 1.0:
            break
        wider_window = window * min(ratios[2], 4.0) * (1.0 + ACCELERATION_SLACK)
        wider = _smoothed_piece(arc, law, wider_window)
        wider_ratios, wider_spots = _excess(wider, limits, period)
        if not wider_ratios[2] < 0.9 * ratios[2]:
            break  # the jerk is the path's own, not the jumps': slow down where it is
        narrow = window
        window, piece, ratios, spots = wider_window, wider, wider_ratios, wider_spots
    if window > narrow and ratios[2] <= 1.0:
        # The jerk falls with the window, but not in proportion: the narrowest that holds,
        # by bisection between one that breaks the limits and one that keeps them.
        for _ in range(WINDOW_BISECTIONS):
            middle = 0.5 * (narrow + window)
            candidate = _smoothed_piece(arc, law, middle)
            candidate_ratios, candidate_spots = _excess(candidate, limits, period)
            if candidate_ratios[2] <= 1.0:
                window, piece, ratios, spots = middle, candidate, candidate_ratios, candidate_spots
            else:
                narrow = middle
    return law, window, piece, ratios, spots


def _verified_timing(
    arc: _ArcPath, point_count: int, limits: Limits, period: float, deadline: Deadline
) -> _TimedPiece | None:
    """TOPP-RA, smoothed, then verified (`_excess`). Where a jerk limit slips by the jumps of
    TOPP-RA's path acceleration, a wider window; where any limit slips at a place (a sharp
    bend of the path that the smoothed law cannot follow in time), TOPP-RA again with the
    path speed capped there; what is left after a few rounds stretched away in time."""
    grid = int(np.clip(2 * point_count, 200, 2000))
    # TOPP-RA saturates the limits at its grid points: leave the room the probe's margin
    # would take, so most legs are timed once.
    v_limit = limits.velocity * ((1.0 - VELOCITY_SLACK) / PROBE_MARGIN)
    a_limit = limits.acceleration * ((1.0 - ACCELERATION_SLACK) / PROBE_MARGIN)
    first_try = _windowed(arc, v_limit, a_limit, grid, limits, period, deadline)
    if first_try is None:
        return None
    law, window, piece, ratios, spots = first_try
    # A window widened for the jerk limits costs its width: where it grew, a gentler
    # acceleration (narrower jumps, a narrower window) may end sooner; keep the fastest.
    scale = 1.0
    while window > 2.0 * READING_WINDOW * period and scale > 1.0 / 64.0:
        scale /= 2.0
        gentler = _windowed(arc, v_limit, a_limit * scale, grid, limits, period, deadline)
        if gentler is None or not gentler[2].duration < piece.duration:
            break
        law, window, piece, ratios, spots = gentler
    cap = np.full(law.ss.size, np.inf)
    for round_ in range(LOCAL_TRIES):
        if ratios.max() <= 1.0:
            return piece
        deadline.check()
        if round_ >= LOCAL_ONLY and len(spots) > 1:
            # The overshoots keep turning up elsewhere (the path's curvature wiggles all
            # along): tighten the boxes by them as well.
            v_limit = v_limit / max(ratios[0], 1.0) * (1.0 - VELOCITY_SLACK)
            a_limit = a_limit / max(ratios[1], 1.0) * (1.0 - ACCELERATION_SLACK)
        cap = _capped_where(law, window, spots, cap)
        capped = _topp_law(arc, v_limit, a_limit * scale, grid, deadline, cap)
        if capped is None:
            break
        law = capped
        piece = _smoothed_piece(arc, law, window)
        ratios, spots = _excess(piece, limits, period)
    return piece if ratios.max() <= 1.0 else _stretched_until_kept(piece, ratios, limits, period)


def _capped_where(law: Parameterization, window: float, spots, cap: np.ndarray) -> np.ndarray:
    """`cap` (sdot^2 at TOPP-RA's gridpoints) lowered where the smoothed motion broke a limit:
    the motion at [start, end] is TOPP-RA's over [start - window, end], slowed there by the
    spot's factor."""
    x = law.velocities**2
    cap = cap.copy()
    for start, end, slowdown in spots:
        s_from, s_to = law.state(np.array([start - window, end]))[0]
        first = max(int(np.searchsorted(law.ss, s_from)) - 1, 0)
        last = min(int(np.searchsorted(law.ss, s_to, side="right")) + 1, law.ss.size)
        slower = x[first:last] / slowdown**2 * (1.0 - ACCELERATION_SLACK)
        cap[first:last] = np.minimum(cap[first:last], slower)
    return np.maximum(cap, 1e-12)


def _stretched_until_kept(piece: _TimedPiece, ratios, limits: Limits, period: float):
    """What is left goes by stretching time uniformly: velocities scale by 1/k,
    accelerations by 1/k^2 and jerks by 1/k^3; the stretched samples are read again."""
    base, factor = piece, 1.0
    for _ in range(STRETCH_TRIES):
        factor *= max(ratios[0], math.sqrt(ratios[1]), math.cbrt(ratios[2]), 1.0) * (1.0 + 1e-6)
        piece = _stretched(base, factor)
        ratios, _ = _excess(piece, limits, period)
        if ratios.max() <= 1.0:
            break
    return piece


def _sampled_state(piece: _TimedPiece, times: np.ndarray, period: float):
    """(q, qd, qdd, tau) as a sample reports them at local `times`: qdd is the motion's mean
    acceleration over the period around each sample (the difference of its exact velocities
    half a period either side), so wiggles of the path's curvature shorter than a period do
    not alias into the samples, taken within the sample's leg; at each leg's ends, rest."""
    q, qd, _, tau = piece.evaluate(times)
    ends = np.cumsum(piece.legs)
    leg = np.minimum(np.searchsorted(ends, times, side="left"), len(ends) - 1)
    start, end = ends[leg] - np.asarray(piece.legs)[leg], ends[leg]
    half = 0.5 * period
    after, before = np.minimum(times + half, end), np.maximum(times - half, start)
    qdd = (piece.rates(after)[0] - piece.rates(before)[0]) / np.maximum(after - before, 1e-12)[
        :, None
    ]
    rest = np.isclose(times, start, rtol=0.0, atol=1e-12) | np.isclose(
        times, end, rtol=0.0, atol=1e-12
    )
    qd[rest] = qdd[rest] = 0.0
    return q, qd, qdd, tau


def _segment_times(duration: float, period: float) -> np.ndarray:
    """0, period, 2 period, ... and the exact end, the last interval 0.5 to 1.5 periods."""
    if duration <= 0.0:
        return np.zeros(1)
    times = np.arange(0.0, duration, period)
    if times.size > 1 and duration - times[-1] < 0.5 * period:
        times = times[:-1]
    return np.append(times, duration)


def _piece_times(piece: _TimedPiece, period: float) -> np.ndarray:
    """Local sample times of a piece: each leg on its own grid with its exact end."""
    parts, start = [np.zeros(1)], 0.0
    for duration in piece.legs:
        parts.append(start + _segment_times(duration, period)[1:])
        start += duration
    return np.concatenate(parts)


def sample_count(pieces: list[_TimedPiece], period: float) -> int:
    return 1 + sum(len(_segment_times(d, period)) - 1 for p in pieces for d in p.legs)


def sample(
    pieces: list[_TimedPiece],
    n: int,
    period: float,
    max_points: int | None = None,
    deadline: Deadline = NO_DEADLINE,
) -> Timed:
    """Every piece's legs on their own uniform grids with their exact ends: each segment
    starts and ends on a sample (at rest), and consecutive segments share that sample
    (`_sampled_state`)."""
    count = sample_count(pieces, period)
    total = float(sum(p.duration for p in pieces))
    if max_points is not None and count > max_points:
        raise TooManyPoints(count, total, max_points)
    time_parts: list[np.ndarray] = [np.zeros(1)]
    position_parts: list[np.ndarray] = []
    velocity_parts: list[np.ndarray] = []
    acceleration_parts: list[np.ndarray] = []
    tau_parts: list[np.ndarray] = []
    bounds = []
    start, first = 0.0, 0
    for k, piece in enumerate(pieces):
        deadline.check()
        local = _piece_times(piece, period)
        q, qd, qdd, tk = _sampled_state(piece, local, period)
        skip = 0 if k == 0 else 1  # the first sample is the previous segment's last
        position_parts.append(q[skip:])
        velocity_parts.append(qd[skip:])
        acceleration_parts.append(qdd[skip:])
        tau_parts.append(tk[skip:])
        time_parts.append(start + local[1:])
        bounds.append((first, first + len(local) - 1))
        first += len(local) - 1
        start += piece.duration
    times = np.concatenate(time_parts)
    positions, velocities = np.vstack(position_parts), np.vstack(velocity_parts)
    accelerations = np.vstack(acceleration_parts)
    return Timed(times, positions, velocities, accelerations, np.concatenate(tau_parts), bounds)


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
