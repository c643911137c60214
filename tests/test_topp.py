"""solver.topp (TOPP-RA of our own, numba) against the toppra package as the oracle: the same
path derivatives, gridpoints and limits are given to both (toppra with its defaults: seidel
solver, JointAccelerationConstraint's Interpolation scheme, ParametrizeConstAccel), and the
durations, speed profiles and limits are compared.

Measured (seeds below): durations agree to ~2e-9 relative and the speeds at the gridpoints
to ~7e-8 of the peak speed. The residue is toppra's velocity bound, which its Cython helper
rounds to float32 (`cdef float sdmax`); rounding ours the same way makes the two agree to
1e-15. The tolerances asserted are looser by far, and far inside the 0.5% asked for.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import PchipInterpolator

from solver.topp import _normalised, _pairs, _project, _velocity_bound, time_optimal

toppra = pytest.importorskip("toppra")
toppra_algorithm = pytest.importorskip("toppra.algorithm")
toppra_constraint = pytest.importorskip("toppra.constraint")
toppra_interpolator = pytest.importorskip("toppra.interpolator")

DURATION = 1e-6  # relative duration difference allowed (asked: 0.5%; measured ~2e-9)
SPEED = 1e-6  # sdot difference allowed, relative to the peak sdot (measured ~7e-8)
VELOCITY_GRID = 1e-6  # |qd| over the limit allowed at the gridpoints (relative)
# |qdd| over the limit allowed at both ends of every interval (relative; asked: 1e-3). The
# Interpolation scheme holds the box exactly there for the LP's u; what is left is the
# forward pass's margin (x_i+1 lowered by 1e-8, as toppra does), which shifts the interval's
# constant sddot by 1e-8 / (2 d_i): ~1e-5 of the limit measured on these grids.
ACCELERATION_ENDS = 1e-4


class PchipPath(toppra_interpolator.AbstractGeometricPath):
    """PCHIP through the points (scipy), callable as path(s, order) like toppra's paths."""

    def __init__(self, s: np.ndarray, points: np.ndarray):
        spline = PchipInterpolator(s, points, axis=0)
        self._s, self._dof = s, points.shape[1]
        self._splines = [spline, spline.derivative(1), spline.derivative(2)]

    def __call__(self, path_positions, order: int = 0) -> np.ndarray:
        return self._splines[order](path_positions)

    @property
    def dof(self) -> int:
        return self._dof

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([self._s[0], self._s[-1]])


def random_case(seed: int, n: int = 12, waypoints: int = 20):
    """Waypoints of a random walk at s in [0, 1] and random limits (rad/s, rad/s^2)."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, waypoints)
    points = np.cumsum(rng.normal(scale=0.3, size=(waypoints, n)), axis=0)
    return s, points, rng.uniform(0.5, 3.0, n), rng.uniform(2.0, 20.0, n)


def toppra_grid(path) -> np.ndarray:
    """toppra's own choice of gridpoints (its defaults in ParameterizationAlgorithm)."""
    return np.array(
        toppra_interpolator.propose_gridpoints(path, max_err_threshold=1e-3, min_nb_points=100)
    )


def timing_grid(s: np.ndarray, grid: int = 500) -> np.ndarray:
    """solver/timing.py's gridpoints: a uniform grid and the path's own knots."""
    return np.unique(np.concatenate([np.linspace(0.0, 1.0, grid), s]))


def oracle(path, grid, velocity, acceleration, start=0.0, end=0.0):
    constraints = [
        toppra_constraint.JointVelocityConstraint(np.column_stack([-velocity, velocity])),
        toppra_constraint.JointAccelerationConstraint(
            np.column_stack([-acceleration, acceleration])
        ),
    ]
    instance = toppra_algorithm.TOPPRA(
        constraints, path, gridpoints=grid, parametrizer="ParametrizeConstAccel"
    )
    return instance.compute_trajectory(start, end)


def ours(path, grid, velocity, acceleration, start=0.0, end=0.0):
    return time_optimal(grid, path(grid, 1), path(grid, 2), velocity, acceleration, start, end)


def assert_matches(mine, theirs) -> None:
    assert mine is not None and theirs is not None
    np.testing.assert_array_equal(mine.ss, theirs._ss)
    assert abs(mine.duration - theirs.duration) <= DURATION * theirs.duration
    peak = np.max(theirs._velocities)
    np.testing.assert_allclose(mine.velocities, theirs._velocities, rtol=0.0, atol=SPEED * peak)
    np.testing.assert_allclose(mine.ts, theirs._ts, rtol=0.0, atol=DURATION * theirs.duration)


def worst_ratios(path, trajectory, velocity, acceleration):
    """Worst |qd| / v and |qdd| / a over samples (s, sdot, sddot), as a controller would
    evaluate them: qd = q'(s) sdot, qdd = q''(s) sdot^2 + q'(s) sddot."""
    s, speed, path_acceleration = trajectory
    first, second = path(s, 1), path(s, 2)
    qd = first * speed[:, None]
    qdd = second * (speed**2)[:, None] + first * path_acceleration[:, None]
    return np.max(np.abs(qd) / velocity), np.max(np.abs(qdd) / acceleration)


@pytest.mark.parametrize("seed", range(8))
def test_random_spline_paths_match_toppra(seed):
    s, points, velocity, acceleration = random_case(seed)
    path = toppra.SplineInterpolator(s, points)
    grid = toppra_grid(path)
    assert_matches(
        ours(path, grid, velocity, acceleration), oracle(path, grid, velocity, acceleration)
    )


@pytest.mark.parametrize("monotone", [False, True], ids=["spline", "pchip"])
def test_timing_grid_matches_toppra(monotone):
    s, points, velocity, acceleration = random_case(100)
    path = PchipPath(s, points) if monotone else toppra.SplineInterpolator(s, points)
    grid = timing_grid(s)
    assert_matches(
        ours(path, grid, velocity, acceleration), oracle(path, grid, velocity, acceleration)
    )


def test_pchip_path_matches_toppra():
    s, points, velocity, acceleration = random_case(7, waypoints=30)
    path = PchipPath(s, points)
    grid = toppra_grid(path)
    assert_matches(
        ours(path, grid, velocity, acceleration), oracle(path, grid, velocity, acceleration)
    )


@pytest.mark.parametrize("monotone", [False, True], ids=["spline", "pchip"])
def test_keep_speed_virtual_coordinate(monotone):
    """timing.py's keep-speed trick: the reference time tau as a 13th coordinate with a rate
    limit of 1 + 1e-9 and an acceleration limit of 1e12, tau standing still for a while."""
    s, points, velocity, acceleration = random_case(11)
    rng = np.random.default_rng(11)
    tau = np.concatenate([[0.0], np.cumsum(rng.uniform(0.2, 1.0, s.size - 1))])
    tau[6:10] = tau[6]  # the reference held while the joints move
    points = np.column_stack([points, tau])
    velocity, acceleration = np.append(velocity, 1.0 + 1e-9), np.append(acceleration, 1e12)
    path = PchipPath(s, points) if monotone else toppra.SplineInterpolator(s, points)
    grid = timing_grid(s, 400)
    mine = ours(path, grid, velocity, acceleration)
    assert_matches(mine, oracle(path, grid, velocity, acceleration))
    rate = np.abs(path(grid, 1)[:, -1]) * mine.velocities
    assert np.max(rate) <= (1.0 + 1e-9) * (1.0 + VELOCITY_GRID)
    assert np.max(rate) > 0.999  # the reference rate does pace the motion somewhere


@pytest.mark.parametrize("seed", range(4))
def test_limits_hold(seed):
    """At the gridpoints the velocity box holds, and at both ends of every interval (with
    that interval's sddot) the acceleration box: the discretisation's guarantee. Between
    gridpoints neither is enforced (toppra's neither), so on a probe ten times denser than
    the gridpoints ours must only be no worse than toppra's: measured up to ~0.8% over the
    velocity and ~2% over the acceleration limits here (which timing.py's verification
    catches and retries), and over 100% with PCHIP's discontinuous q''."""
    s, points, velocity, acceleration = random_case(seed)
    path = toppra.SplineInterpolator(s, points)
    grid = toppra_grid(path)
    mine, theirs = (
        ours(path, grid, velocity, acceleration),
        oracle(path, grid, velocity, acceleration),
    )
    first, second = path(grid, 1), path(grid, 2)
    qd = first * mine.velocities[:, None]
    assert np.all(np.abs(qd) <= velocity * (1.0 + VELOCITY_GRID))
    x = mine.velocities**2
    for end in (slice(None, -1), slice(1, None)):  # each interval's start and end
        qdd = second[end] * x[end, None] + first[end] * mine.us[:, None]
        assert np.all(np.abs(qdd) <= acceleration * (1.0 + ACCELERATION_ENDS))

    t = np.linspace(0.0, mine.duration, 10 * grid.size + 1)
    v_mine, a_mine = worst_ratios(path, mine.state(t), velocity, acceleration)
    t_theirs = t * (theirs.duration / mine.duration)
    v_theirs, a_theirs = worst_ratios(path, theirs._eval_params(t_theirs), velocity, acceleration)
    assert v_mine <= v_theirs + VELOCITY_GRID and a_mine <= a_theirs + ACCELERATION_ENDS
    assert v_mine < 1.02 and a_mine < 1.05


def test_state_matches_toppra_evaluation():
    s, points, velocity, acceleration = random_case(3)
    path = toppra.SplineInterpolator(s, points)
    grid = timing_grid(s, 300)
    mine, theirs = (
        ours(path, grid, velocity, acceleration),
        oracle(path, grid, velocity, acceleration),
    )
    t = np.linspace(0.0, mine.duration, 3001)
    s_mine, speed_mine, _ = mine.state(t)
    s_theirs, speed_theirs, _ = theirs._eval_params(np.minimum(t, theirs.duration))
    np.testing.assert_allclose(s_mine, s_theirs, rtol=0.0, atol=1e-6)
    np.testing.assert_allclose(speed_mine, speed_theirs, rtol=0.0, atol=SPEED * speed_theirs.max())
    # Outside [0, duration] the state is the end's.
    s_out, speed_out, _ = mine.state(np.array([-1.0, mine.duration + 1.0]))
    np.testing.assert_allclose(s_out, [0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(speed_out, [0.0, 0.0], atol=1e-9)


def test_rest_to_rest():
    s, points, velocity, acceleration = random_case(5)
    path = toppra.SplineInterpolator(s, points)
    mine = ours(path, timing_grid(s, 200), velocity, acceleration)
    assert mine.velocities[0] == 0.0 and mine.velocities[-1] == 0.0
    assert mine.ts[0] == 0.0 and np.all(np.diff(mine.ts) > 0.0)
    assert np.all(mine.velocities[1:-1] > 0.0)
    s_ends, speed_ends, _ = mine.state(np.array([0.0, mine.duration]))
    np.testing.assert_allclose(s_ends, [0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(speed_ends, [0.0, 0.0], atol=1e-9)
    assert not mine.velocities.flags.writeable  # the record is frozen, its arrays too


def test_boundary_speeds_match_toppra():
    s, points, velocity, acceleration = random_case(2)
    path = toppra.SplineInterpolator(s, points)
    grid = timing_grid(s, 300)
    top = np.sqrt(_velocity_bound(path(grid, 1), velocity))
    start, end = 0.5 * top[0], 0.8 * top[-1]
    mine = ours(path, grid, velocity, acceleration, start, end)
    assert_matches(mine, oracle(path, grid, velocity, acceleration, start, end))
    assert mine.velocities[-1] == pytest.approx(end, rel=1e-15)
    assert mine.velocities[0] == pytest.approx(start, rel=1e-15)


def test_infeasible_cases_return_none():
    s, points, velocity, acceleration = random_case(2)
    path = toppra.SplineInterpolator(s, points)
    grid = timing_grid(s, 300)
    top = np.sqrt(_velocity_bound(path(grid, 1), velocity))
    # End or start faster than the velocity box permits there: both find nothing.
    assert ours(path, grid, velocity, acceleration, end=2.0 * top[-1]) is None
    assert oracle(path, grid, velocity, acceleration, end=2.0 * top[-1]) is None
    assert ours(path, grid, velocity, acceleration, start=1.01 * top[0]) is None
    assert oracle(path, grid, velocity, acceleration, start=1.01 * top[0]) is None
    # With accelerations to spare, toppra reaches such an end speed over the last interval,
    # breaking the velocity box at s_N (it never checks it there); ours refuses.
    huge = np.full_like(acceleration, 1e9)
    theirs = oracle(path, grid, velocity, huge, end=1.5 * top[-1])
    assert theirs is not None and theirs._velocities[-1] > 1.4 * top[-1]
    assert ours(path, grid, velocity, huge, end=1.5 * top[-1]) is None
    # Two gridpoints at rest at both ends: toppra's duration is infinite; ours None.
    assert ours(path, np.array([0.0, 1.0]), velocity, acceleration) is None


def test_rows_with_zero_path_derivative_match_toppra():
    """A joint with a turning point on a gridpoint (q' = 0, q'' != 0: bounds x alone), a
    joint that never moves (q' = q'' = 0) and one path that stands still everywhere."""
    s = np.linspace(0.0, 1.0, 11)
    points = np.column_stack([(s - 0.5) ** 2, np.sin(3.0 * s), np.zeros_like(s), s])
    path = toppra.SplineInterpolator(s, points)
    grid = np.linspace(0.0, 1.0, 101)
    velocity, acceleration = np.ones(4), np.array([2.0, 3.0, 1.0, 4.0])
    assert path(np.array([0.5]), 1)[0, 0] == pytest.approx(0.0, abs=1e-12)
    assert_matches(
        ours(path, grid, velocity, acceleration), oracle(path, grid, velocity, acceleration)
    )
    still = toppra.SplineInterpolator(s, np.zeros((11, 3)))
    assert_matches(
        ours(still, grid, np.ones(3), np.ones(3)), oracle(still, grid, np.ones(3), np.ones(3))
    )


def test_bad_inputs_raise():
    grid = np.linspace(0.0, 1.0, 5)
    first, second = np.ones((5, 2)), np.zeros((5, 2))
    limits = np.ones(2)
    with pytest.raises(ValueError):
        time_optimal(grid[::-1], first, second, limits, limits)
    with pytest.raises(ValueError):
        time_optimal(grid, first[:4], second, limits, limits)
    with pytest.raises(ValueError):
        time_optimal(grid, first, second, -limits, limits)
    with pytest.raises(ValueError):
        time_optimal(grid, first, second, limits, limits, start_speed=-1.0)


def test_projection_newton_matches_pairs():
    """The backward pass's 2-variable LP: Newton's method on H against the exhaustive
    Fourier-Motzkin elimination (its fallback), on random polygons in (u, x)."""
    rng = np.random.default_rng(0)
    for _ in range(300):
        m = int(rng.integers(2, 40))
        a, b = rng.normal(size=m), rng.normal(size=m)
        a[rng.random(m) < 0.1] = 0.0  # rows bounding x alone
        c = -rng.uniform(0.0, 2.0, m) + rng.normal(scale=0.3, size=m) * (rng.random() < 0.3)
        p, q, up = np.empty(m + 2), np.empty(m + 2), np.empty(m + 2, dtype=np.bool_)
        lo, hi = _project(a, b, c, 0.0, 50.0, p, q, up)
        count, x_lo, x_hi = _normalised(a, b, c, 0.0, 50.0, p, q, up)
        pair_lo, pair_hi = _pairs(p, q, up, count, x_lo, x_hi) if x_lo <= x_hi else (1.0, 0.0)
        if pair_lo > pair_hi + 1e-9:
            assert lo > hi
        else:
            assert lo == pytest.approx(pair_lo, abs=1e-9) and hi == pytest.approx(pair_hi, abs=1e-9)


def test_start_speed_slack():
    """toppra accepts a start state up to 1e-5 (unit/s)^2 outside K_0 and keeps it, which at
    low speeds breaks the velocity box at s_0 by far; ours starts at K_0's top instead."""
    s, points, velocity, acceleration = random_case(2)
    path = toppra.SplineInterpolator(s, points)
    grid = timing_grid(s, 300)
    velocity = 0.01 * velocity
    top = np.sqrt(_velocity_bound(path(grid, 1), velocity))
    start = np.sqrt(top[0] ** 2 + 0.8e-5)
    theirs = oracle(path, grid, velocity, acceleration, start=start)
    mine = ours(path, grid, velocity, acceleration, start=start)
    assert theirs._velocities[0] == start and start > 1.05 * top[0]
    assert mine.velocities[0] <= top[0] * (1.0 + 1e-12)
    assert mine.duration == pytest.approx(theirs.duration, rel=1e-2)
