"""Time-optimal path parameterisation by reachability analysis (TOPP-RA: Pham & Pham, "A New
Approach to Time-Optimal Path Parameterization Based on Reachability Analysis", IEEE T-RO
2018) under joint velocity and acceleration boxes, compiled with numba. It computes what
solver/timing.py asks of the `toppra` package (TOPPRA with its seidel solver,
JointVelocityConstraint, JointAccelerationConstraint in its default Interpolation
discretisation, ParametrizeConstAccel), without the package.

Units: the path parameter s is in the path's own unit (called "unit" below, e.g. normalised
arc length); q in rad (or m); time in s. The state at gridpoint s_i is x_i = sdot_i^2
(unit^2/s^2); the control u_i = sddot (unit/s^2) is constant on [s_i, s_i+1], so
x_i+1 = x_i + 2 d_i u_i with d_i = s_i+1 - s_i.

Stage i (i < N, K = N + 1 gridpoints) constrains (u, x_i) as toppra does:
- velocity, collocated: 0 <= x_i <= min_j (v_j / |q'_j(s_i)|)^2 (no bound where q'_j = 0),
  capped at X_MAX (toppra's seidel wrapper bounds x there too);
- acceleration, interpolated: |q'_j(s_i) u + q''_j(s_i) x_i| <= a_j at s_i, and the same at
  s_i+1 with x_i+1 = x_i + 2 d_i u substituted:
  |(q'_j(s_i+1) + 2 d_i q''_j(s_i+1)) u + q''_j(s_i+1) x_i| <= a_j. Both ends of every
  interval keep the box under that interval's u.
Backward pass: K_N = {end_speed^2}; K_i is the projection on x of the stage's polygon in
(u, x) with x + 2 d_i u in K_i+1 (the 2-variable LP's max and min of x, which toppra's
seidel solver finds): with the rows as bounds on u, x is feasible where the lowest upper
bound minus the highest lower bound, a concave piecewise-linear H(x), is >= 0, and Newton's
method on H reaches either end of that interval in a few steps (every pair of rows, i.e.
Fourier-Motzkin elimination of u, where rounding stalls it). Forward pass: from
x_0 = start_speed^2 the largest u keeping x_i+1 in K_i+1 (a 1-variable LP), with toppra's
safety margins and retries. Times: dt_i = 2 d_i / (sdot_i + sdot_i+1), as
ParametrizeConstAccel; toppra's own numbers are matched to ~1e-9 (see tests/test_topp.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

X_MAX = 1e8  # unit^2/s^2: bound on x = sdot^2 (toppra seidel's VAR_MAX)
U_MAX = 1e8  # unit/s^2: bound on |u| = |sddot| (toppra seidel's VAR_MIN, VAR_MAX)
A_TINY = 1e-10  # rows with |coefficient of u| at or below this bound x only (seidel's TINY)
STEP_MARGIN = 1e-8  # unit^2/s^2: x_i+1 drawn inside K_i+1 by this (toppra's TINY) ...
STEP_FACTOR = 0.9999  # ... or by this factor, whichever moves it less (toppra's forward pass)
RETRY_FACTOR = 0.999  # a forward step found infeasible lowers x_i by this factor or by
MAX_TRIES = 10  # STEP_MARGIN, whichever moves it less, up to MAX_TRIES times (toppra's)
START_SLACK = 1e-5  # unit^2/s^2: start state accepted this far outside K_0 (toppra's SMALL)
PARALLEL = 1e-12  # relative: two rows this close to parallel are treated as parallel
FEASIBLE = 1e-12  # relative: u-bounds crossing by this little (rounding) still meet
END_SLACK = 1e-9  # relative: end state accepted this far above the velocity bound


@dataclass(frozen=True)
class Parameterization:
    """Constant path acceleration between gridpoints (toppra's ParametrizeConstAccel)."""

    ss: np.ndarray  # (K,) gridpoints s_i (unit)
    velocities: np.ndarray  # (K,) sdot at the gridpoints (unit/s, >= 0)
    us: np.ndarray  # (K-1,) sddot on [s_i, s_i+1] (unit/s^2)
    ts: np.ndarray  # (K,) time at each gridpoint (s), ts[0] = 0

    @property
    def duration(self) -> float:
        """Total time (s)."""
        return float(self.ts[-1])

    def state(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(s, sdot, sddot) at times t (s; clipped to [0, duration]), in unit, unit/s and
        unit/s^2; vectorised over t. s is kept within [ss[0], ss[-1]] and sdot >= 0 against
        rounding at the end."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        index = np.clip(np.searchsorted(self.ts, t, side="right") - 1, 0, len(self.us) - 1)
        dt = t - self.ts[index]
        u = self.us[index]
        speed = self.velocities[index]
        s = self.ss[index] + dt * (speed + 0.5 * dt * u)
        return np.clip(s, self.ss[0], self.ss[-1]), np.maximum(speed + dt * u, 0.0), u


@njit(cache=True)
def _stage_rows(i, ss, first, second, acceleration, a, b, c):
    """Stage i's acceleration box as rows a u + b x + c <= 0 (4 n of them, in the first
    4 n entries), in toppra's Interpolation scheme: the box at s_i and at s_i+1."""
    delta = ss[i + 1] - ss[i]
    for j in range(first.shape[1]):
        a0, b0 = first[i, j], second[i, j]
        a1, b1 = first[i + 1, j] + 2.0 * delta * second[i + 1, j], second[i + 1, j]
        limit = acceleration[j]
        k = 4 * j
        a[k], b[k], c[k] = a0, b0, -limit
        a[k + 1], b[k + 1], c[k + 1] = -a0, -b0, -limit
        a[k + 2], b[k + 2], c[k + 2] = a1, b1, -limit
        a[k + 3], b[k + 3], c[k + 3] = -a1, -b1, -limit


@njit(cache=True)
def _next_rows(delta, next_low, next_high, a, b, c):
    """The last two rows: next_low <= x + 2 delta u <= next_high."""
    m = a.size
    a[m - 2], b[m - 2], c[m - 2] = -2.0 * delta, -1.0, next_low
    a[m - 1], b[m - 1], c[m - 1] = 2.0 * delta, 1.0, -next_high


@njit(cache=True)
def _normalised(a, b, c, x_low, x_high, p, q, up):
    """Rows a u + b x + c <= 0 as bounds on u: u <= p x + q where a > 0 (up), u >= p x + q
    where a < 0 (p = -b/a, q = -c/a), then the u box [-U_MAX, U_MAX]; rows with |a| at most
    A_TINY bound x alone and narrow [x_low, x_high]. Returns (count, lo, hi): the bounds on u
    are the first count entries of p, q, up; lo > hi where the x-only rows conflict."""
    lo, hi = x_low, x_high
    count = 0
    for k in range(a.size):
        if abs(a[k]) <= A_TINY:
            if b[k] > 0.0:
                hi = min(hi, -c[k] / b[k])
            elif b[k] < 0.0:
                lo = max(lo, -c[k] / b[k])
            elif c[k] > 0.0:
                return 0, 1.0, 0.0
        else:
            p[count], q[count], up[count] = -b[k] / a[k], -c[k] / a[k], a[k] > 0.0
            count += 1
    p[count], q[count], up[count] = 0.0, U_MAX, True
    p[count + 1], q[count + 1], up[count + 1] = 0.0, -U_MAX, False
    return count + 2, lo, hi


@njit(cache=True)
def _gap(p, q, up, count, x, direction):
    """At x: H = (lowest upper bound on u) - (highest lower bound), the slope of H along
    `direction` (-1: left derivative, +1: right) from the active bounds, and H's rounding
    scale. H is concave; x is feasible where H >= 0."""
    upper, lower = np.inf, -np.inf
    top, bottom = 0, 0  # the active bounds
    for k in range(count):
        value = p[k] * x + q[k]
        if up[k]:
            if value < upper or (value == upper and direction * p[k] < direction * p[top]):
                upper, top = value, k
        elif value > lower or (value == lower and direction * p[k] > direction * p[bottom]):
            lower, bottom = value, k
    scale = abs(p[top] * x) + abs(q[top]) + abs(p[bottom] * x) + abs(q[bottom])
    return upper - lower, p[top] - p[bottom], scale


@njit(cache=True)
def _edge(p, q, up, count, x, direction):
    """Newton's method on the concave, piecewise-linear H from x (infeasible side) along
    `direction` (-1 from above, +1 from below) to the edge of the feasible x. Each tangent
    lies above H, so no step passes the edge; it ends in a few steps. Returns (x, status):
    0 found, 1 no feasible x that way, 2 no progress (rounding: use _pairs)."""
    for _ in range(64):
        h, slope, scale = _gap(p, q, up, count, x, direction)
        if h >= -FEASIBLE * max(scale, 1.0):
            return x, 0
        if not direction * slope > 0.0:
            return x, 1
        step = x - h / slope
        if not direction * (step - x) > 0.0:
            return x, 2
        x = step
    return x, 2


@njit(cache=True)
def _pairs(p, q, up, count, lo, hi):
    """[lo, hi] narrowed by every (lower, upper) pair of bounds on u: p_k x + q_k <= p_r x +
    q_r (Fourier-Motzkin elimination of u, exact for two variables; O(count^2))."""
    for r in range(count):
        if not up[r]:
            continue
        for k in range(count):
            if up[k]:
                continue
            slope, gap = p[k] - p[r], q[r] - q[k]  # slope x <= gap
            if abs(slope) <= PARALLEL * (abs(p[k]) + abs(p[r])):
                if gap < -PARALLEL * (abs(q[k]) + abs(q[r])):
                    return 1.0, 0.0
            elif slope > 0.0:
                hi = min(hi, gap / slope)
            else:
                lo = max(lo, gap / slope)
    return lo, hi


@njit(cache=True)
def _project(a, b, c, x_low, x_high, p, q, up):
    """[lo, hi]: the x in [x_low, x_high] for which some u in [-U_MAX, U_MAX] satisfies every
    row a u + b x + c <= 0 (the 2-variable LP's min and max of x); lo > hi where there is
    none. p, q, up are work arrays of a.size + 2 entries."""
    count, x_lo, x_hi = _normalised(a, b, c, x_low, x_high, p, q, up)
    if not x_lo <= x_hi:
        return 1.0, 0.0
    hi, status_hi = _edge(p, q, up, count, x_hi, -1.0)
    lo, status_lo = _edge(p, q, up, count, x_lo, 1.0)
    if status_hi == 2 or status_lo == 2:
        return _pairs(p, q, up, count, x_lo, x_hi)
    if status_hi == 1 or status_lo == 1:
        return 1.0, 0.0
    return lo, hi


@njit(cache=True)
def _max_u(a, b, c, x):
    """The largest u in [-U_MAX, U_MAX] with a u + b x + c <= 0 for every row whose |a|
    exceeds A_TINY (toppra's 1-variable LP, which skips the others); NaN if none."""
    lo, hi = -U_MAX, U_MAX
    for k in range(a.size):
        if a[k] > A_TINY:
            hi = min(hi, -(b[k] * x + c[k]) / a[k])
        elif a[k] < -A_TINY:
            lo = max(lo, -(b[k] * x + c[k]) / a[k])
    return hi if lo <= hi else np.nan


@njit(cache=True)
def _controllable_sets(ss, first, second, acceleration, x_max, x_end):
    """Backward pass: the controllable sets K_i = [low_i, high_i] (unit^2/s^2), from
    K_N = {x_end}. Returns (low, high, stage): stage is -1, or the first stage found empty."""
    n_points = ss.size
    low, high = np.zeros(n_points), np.zeros(n_points)
    m = 4 * first.shape[1] + 2
    a, b, c = np.empty(m), np.empty(m), np.empty(m)
    p, q, up = np.empty(m + 2), np.empty(m + 2), np.empty(m + 2, dtype=np.bool_)
    low[-1] = high[-1] = x_end
    for i in range(n_points - 2, -1, -1):
        _stage_rows(i, ss, first, second, acceleration, a, b, c)
        _next_rows(ss[i + 1] - ss[i], low[i + 1], high[i + 1], a, b, c)
        lo, hi = _project(a, b, c, 0.0, x_max[i], p, q, up)
        if math.isnan(lo) or math.isnan(hi) or lo - hi > 1e-12 * max(1.0, abs(hi)):
            return low, high, i
        lo = max(lo, 0.0)
        low[i], high[i] = lo, max(hi, lo)  # hi < lo: a set of one point, up to rounding
    return low, high, -1


@njit(cache=True)
def _forward_pass(ss, first, second, acceleration, low, high, x_start):
    """Greedy forward pass: at each stage the largest u keeping x_i+1 in K_i+1. Returns
    (xs, ok) with xs the states x_i (unit^2/s^2)."""
    n_points = ss.size
    xs = np.zeros(n_points)
    xs[0] = x_start
    m = 4 * first.shape[1] + 2
    a, b, c = np.empty(m), np.empty(m), np.empty(m)
    for i in range(n_points - 1):
        delta = ss[i + 1] - ss[i]
        _stage_rows(i, ss, first, second, acceleration, a, b, c)
        _next_rows(delta, low[i + 1], high[i + 1], a, b, c)
        u = _max_u(a, b, c, xs[i])
        tries = 0
        while math.isnan(u):  # infeasible by rounding: slow down a hair, as toppra does
            if tries == MAX_TRIES:
                return xs, False
            xs[i] = max(xs[i] - STEP_MARGIN, RETRY_FACTOR * xs[i])
            u = _max_u(a, b, c, xs[i])
            tries += 1
        x_next = xs[i] + 2.0 * delta * u
        x_next = max(x_next - STEP_MARGIN, STEP_FACTOR * x_next)
        xs[i + 1] = min(high[i + 1], max(low[i + 1], x_next))
    return xs, True


@njit(cache=True)
def _times(ss, xs):
    """ParametrizeConstAccel: speeds sqrt(x_i), the constant sddot of each interval and the
    gridpoints' times. ok is False where an interval starts and ends at rest (no finite
    time crosses it)."""
    n_points = ss.size
    speeds = np.sqrt(np.maximum(xs, 0.0))
    us, ts = np.zeros(n_points - 1), np.zeros(n_points)
    for i in range(n_points - 1):
        delta = ss[i + 1] - ss[i]
        us[i] = 0.5 * (speeds[i + 1] ** 2 - speeds[i] ** 2) / delta
        mean = speeds[i] + speeds[i + 1]
        if not mean > 0.0:
            return speeds, us, ts, False
        ts[i + 1] = ts[i] + 2.0 * delta / mean
    return speeds, us, ts, True


def _checked(gridpoints, first, second, velocity, acceleration):
    """The inputs as contiguous float64 arrays (gridpoints copied), or ValueError."""
    ss = np.array(gridpoints, dtype=np.float64)
    first = np.ascontiguousarray(first, dtype=np.float64)
    second = np.ascontiguousarray(second, dtype=np.float64)
    velocity = np.ascontiguousarray(velocity, dtype=np.float64)
    acceleration = np.ascontiguousarray(acceleration, dtype=np.float64)
    n = velocity.size
    if ss.ndim != 1 or ss.size < 2 or not np.all(np.diff(ss) > 0.0):
        raise ValueError("gridpoints must be at least 2 strictly increasing values")
    if velocity.shape != (n,) or acceleration.shape != (n,):
        raise ValueError("velocity and acceleration must be (n,)")
    if first.shape != (ss.size, n) or second.shape != (ss.size, n):
        raise ValueError("first and second must be (K, n): K gridpoints, n joints")
    if not (np.all(velocity > 0.0) and np.all(acceleration > 0.0)):
        raise ValueError("velocity and acceleration limits must be positive")
    if not (np.all(np.isfinite(first)) and np.all(np.isfinite(second))):
        raise ValueError("path derivatives must be finite")
    return ss, first, second, velocity, acceleration


def _velocity_bound(first: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """(K,) largest x = sdot^2 (unit^2/s^2) at each gridpoint under the velocity box:
    min_j (v_j / |q'_j|)^2 over the joints that move (q'_j != 0), capped at X_MAX. first is
    q'(s_i) ((K, n), rad/unit), velocity the limits ((n,), rad/s)."""
    with np.errstate(divide="ignore", over="ignore"):
        speed = np.min(velocity / np.abs(first), axis=1)
    return np.minimum(speed * speed, X_MAX)


def time_optimal(
    gridpoints: np.ndarray,
    first: np.ndarray,
    second: np.ndarray,
    velocity: np.ndarray,
    acceleration: np.ndarray,
    start_speed: float = 0.0,
    end_speed: float = 0.0,
    x_cap: np.ndarray | None = None,
) -> Parameterization | None:
    """TOPP-RA (Pham & Pham 2018) under joint velocity and acceleration boxes: first/second
    are q'(s_i), q''(s_i) at the gridpoints ((K, n) each, rad/unit and rad/unit^2, for
    gridpoints (K,) strictly increasing, unit), velocity/acceleration (n,) positive limits
    (rad/s, rad/s^2), start_speed/end_speed sdot at the two ends (unit/s, >= 0); None when
    no parameterisation exists.

    As toppra: the start state may lie up to 1e-5 unit^2/s^2 (in sdot^2) outside K_0 (one
    above K_0 starts at its top), and a forward step infeasible by rounding is retried
    slightly slower. Unlike toppra, the end speed must also keep the velocity box at s_N
    (toppra never checks it), and an interval entered and left at rest gives None (toppra:
    an infinite duration). sdot^2 and |sddot| never exceed X_MAX and U_MAX (toppra's).
    x_cap (K,): a further bound on sdot^2 at each gridpoint (unit^2/s^2; inf: none), where
    the caller needs the path slower than the boxes alone require."""
    ss, first, second, velocity, acceleration = _checked(
        gridpoints, first, second, velocity, acceleration
    )
    if not (start_speed >= 0.0 and end_speed >= 0.0):
        raise ValueError("path speeds must be non-negative")
    x_max = _velocity_bound(first, velocity)
    if x_cap is not None:
        x_max = np.minimum(x_max, x_cap)
    x_start, x_end = float(start_speed) ** 2, float(end_speed) ** 2
    if x_end > x_max[-1] * (1.0 + END_SLACK):
        return None
    low, high, stage = _controllable_sets(ss, first, second, acceleration, x_max, x_end)
    if stage >= 0:
        return None
    if x_start + START_SLACK < low[0] or high[0] + START_SLACK < x_start:
        return None
    xs, ok = _forward_pass(ss, first, second, acceleration, low, high, min(x_start, high[0]))
    if not ok:
        return None
    speeds, us, ts, ok = _times(ss, xs)
    if not ok:
        return None
    for array in (ss, speeds, us, ts):
        array.flags.writeable = False
    return Parameterization(ss, speeds, us, ts)
