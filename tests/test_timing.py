"""Time-optimal timing (TOPP-RA), checked from the returned samples by finite differences."""

from __future__ import annotations

import copy

import numpy as np
import pinocchio as pin
import pytest

import schemas
from planning import example, positions, run
from solver.convert import workcell_from_schema
from solver.jacobians import KinematicState

UR5_VELOCITY = np.array([3.15, 3.15, 3.15, 3.2, 3.2, 3.2] * 2)
UR5_ACCELERATION = np.full(12, 10.0)  # catalog default for URDF arms


def samples(trajectory):
    t = np.array([p.time_from_start for p in trajectory.points])
    q = positions(trajectory)
    v = np.array([p.velocities for p in trajectory.points])
    a = np.array([p.accelerations for p in trajectory.points])
    return t, q, v, a


CASES = {
    "square pinv": ("square_two_ur5", "pinv", 1.0, 1.0),
    "square time-optimal": ("square_two_ur5", "pinv", 1.0, 1.0),
    "square hqp half speed": ("square_two_ur5", "hqp", 0.5, 0.3),
    "screw pinv": ("screw_nut_bolt", "pinv", 1.0, 1.0),
    "reversal hqp": ("reversal_then_mate", "hqp", 1.0, 1.0),
}


@pytest.fixture(scope="module", params=list(CASES))
def timed(request):
    name, mode, velocity_scale, acceleration_scale = CASES[request.param]
    body = example(name)
    body["mode"] = mode
    body["timing"] = {"sample_period": 0.01, "velocity_scale": velocity_scale, "acceleration_scale": acceleration_scale}
    if request.param.endswith("time-optimal"):
        for task in body["tasks"]:
            task["keep_speed"] = False
    trajectory = run(body)
    assert trajectory.status == "succeeded", trajectory.reason
    return body, trajectory, UR5_VELOCITY * velocity_scale, UR5_ACCELERATION * acceleration_scale


def test_each_segment_is_sampled_uniformly_and_ends_on_a_sample_at_rest(timed):
    body, trajectory, _, _ = timed
    t, _, v, _ = samples(trajectory)
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)
    assert not v[0].any() and not v[-1].any()
    assert trajectory.segments[0].start_index == 0 and trajectory.segments[-1].end_index == len(t) - 1
    for before, after in zip(trajectory.segments[:-1], trajectory.segments[1:]):
        assert before.end_index == after.start_index
    for segment in trajectory.segments:
        # Each leg (the segment, or a move's stretch between waypoints) rest to rest, on its
        # own grid: the period, then a last interval of 0.5 to 1.5 periods.
        span = np.arange(segment.start_index, segment.end_index + 1)
        rests = span[~v[span].any(axis=1)]
        assert rests[0] == segment.start_index and rests[-1] == segment.end_index
        for first, last in zip(rests[:-1], rests[1:]):
            steps = np.diff(t[first : last + 1])
            assert np.allclose(steps[:-1], 0.01, atol=1e-12) and 0.005 - 1e-12 <= steps[-1] <= 0.015 + 1e-12
    assert trajectory.metrics.duration == pytest.approx(t[-1])


def test_finite_differences_respect_the_scaled_limits(timed):
    _, trajectory, v_limit, a_limit = timed
    t, q, v, a = samples(trajectory)
    dt = np.diff(t)
    fd_velocity = np.diff(q, axis=0) / dt[:, None]
    assert np.all(np.abs(fd_velocity) <= v_limit * 1.01)
    fd_acceleration = np.diff(fd_velocity, axis=0) / ((dt[1:] + dt[:-1]) / 2)[:, None]
    assert np.all(np.abs(fd_acceleration) <= a_limit * 1.05)
    # The reported values themselves never exceed the limits.
    assert np.all(np.abs(v) <= v_limit + 1e-9) and np.all(np.abs(a) <= a_limit + 1e-9)


def test_reported_velocities_and_accelerations_match_finite_differences(timed):
    _, trajectory, v_limit, a_limit = timed
    t, q, v, a = samples(trajectory)
    dt = np.diff(t)[:, None]
    # Over one period the position moves by the mean velocity (trapezoid rule)...
    mean_velocity = np.diff(q, axis=0) / dt
    assert np.all(np.abs(mean_velocity - (v[1:] + v[:-1]) / 2) <= 0.01 * v_limit)
    # ...and, to the next order, by the corrected trapezoid rule, exact for any motion whose
    # acceleration is a cubic over the period (Euler-Maclaurin): positions, velocities and
    # accelerations tell one story, with no jump of acceleration hidden between samples.
    corrected = (v[1:] + v[:-1]) / 2 * dt + (a[:-1] - a[1:]) * dt**2 / 12
    assert np.all(np.abs(np.diff(q, axis=0) - corrected) <= 5e-3 * dt * v_limit)  # measured 1.3e-3


def test_relative_motion_keeps_its_planned_shape(timed):
    body, trajectory, _, _ = timed
    untimed_body = copy.deepcopy(body)
    untimed_body["timing"]["parameterization"] = "integration"
    untimed = run(untimed_body)
    workcell = workcell_from_schema(schemas.Workcell.model_validate(body["workcell"]))
    path = positions(untimed)
    worst_position = worst_orientation = 0.0
    for q in positions(trajectory):
        # The nearest point of the untimed joint path (a polyline), then compare T_R there.
        nearest = int(np.argmin(np.linalg.norm(path - q, axis=1)))
        candidates = []
        for j in (nearest - 1, nearest):
            if 0 <= j < len(path) - 1:
                a, b = path[j], path[j + 1]
                s = np.clip((q - a) @ (b - a) / max((b - a) @ (b - a), 1e-30), 0.0, 1.0)
                candidates.append(a + s * (b - a))
        on_path = min(candidates, key=lambda p: np.linalg.norm(p - q)) if candidates else path[nearest]
        T_timed = KinematicState(workcell, q).relative_pose.copy()
        T_path = KinematicState(workcell, on_path).relative_pose
        worst_position = max(worst_position, np.linalg.norm(T_timed.translation - T_path.translation))
        worst_orientation = max(worst_orientation, np.linalg.norm(pin.log3(T_timed.rotation.T @ T_path.rotation)))
    assert worst_position <= 0.5e-3 and worst_orientation <= 0.5e-3


def test_each_time_optimal_segment_saturates_a_limit(timed):
    body, trajectory, v_limit, a_limit = timed
    _, _, v, a = samples(trajectory)
    for segment in trajectory.segments:
        task = body["tasks"][segment.task] if segment.task >= 0 else {}
        if task.get("type") in ("screw", "approach") or task.get("keep_speed", task.get("type") == "move"):
            continue  # keeps its own speeds by design; an approach's cap it
        window = slice(segment.start_index, segment.end_index + 1)
        saturation = max((np.abs(v[window]) / v_limit).max(), (np.abs(a[window]) / a_limit).max())
        assert saturation >= 0.95, (segment.type, saturation)


def test_screw_keeps_its_thread_rate():
    body = example("screw_nut_bolt")
    body["secondary"] = {}
    trajectory = run(body)
    assert trajectory.status == "succeeded" and not trajectory.warnings
    screw = trajectory.segments[1]
    t, q, _, _ = samples(trajectory)
    workcell = workcell_from_schema(schemas.Workcell.model_validate(body["workcell"]))
    axis = np.array([0.0, 0.0, -1.0])
    middle = (screw.start_index + screw.end_index) // 2
    R = [KinematicState(workcell, q[k]).relative_pose.rotation.copy() for k in (middle, middle + 10)]
    rate = axis @ pin.log3(R[1] @ R[0].T) / (t[middle + 10] - t[middle])
    assert rate == pytest.approx(body["tasks"][1]["angular_speed"], rel=0.01)


def test_ros2_export_is_one_joint_trajectory_for_both_arms():
    body = example("square_two_ur5")
    body["timing"] = {"ros2": True}
    trajectory = run(body)
    message = trajectory.ros2_joint_trajectory
    assert message.joint_names == trajectory.joint_names and len(message.points) == len(trajectory.points)
    for ros, point in zip(message.points, trajectory.points):
        assert ros.time_from_start.sec + ros.time_from_start.nanosec * 1e-9 == pytest.approx(point.time_from_start, abs=1e-9)
        assert 0 <= ros.time_from_start.nanosec < 10**9
        assert ros.positions == point.positions and ros.velocities == point.velocities


def test_limit_overrides_apply():
    body = example("square_two_ur5")
    body["timing"] = {"limits": [{"joint": "left/shoulder_pan_joint", "velocity": 0.05, "acceleration": 0.5}]}
    trajectory = run(body)
    _, _, v, a = samples(trajectory)
    assert np.abs(v[:, 0]).max() <= 0.05 + 1e-9 and np.abs(a[:, 0]).max() <= 0.5 + 1e-9
    assert trajectory.metrics.duration > run(example("square_two_ur5")).metrics.duration


def test_a_path_that_cannot_be_timed_is_a_failed_trajectory(monkeypatch):
    import solver.timing

    monkeypatch.setattr(solver.timing, "_topp_law", lambda *args, **kwargs: None)  # TOPP-RA finds nothing
    trajectory = run(example("square_two_ur5"))
    assert trajectory.status == "failed" and trajectory.failure.kind == "timing" and trajectory.failure.task == 0
    assert trajectory.reason.startswith("task 0 (move): the path cannot be timed")
    # What is returned is what can run: the start, at rest (nothing untimed).
    assert len(trajectory.points) == 1 and not any(trajectory.points[0].velocities)


@pytest.mark.parametrize("name", ["square_two_ur5", "screw_nut_bolt", "reversal_then_mate"])
def test_every_segment_of_the_examples_times_as_toppra_does(name, monkeypatch):
    """The compiled TOPP-RA (solver/topp.py) against the toppra package, the oracle, on every
    path the examples' timing hands it (both modes): the same path, gridpoints and limits give
    the same duration within 0.5% (measured: 1e-8, toppra's float32 velocity bound)."""
    toppra = pytest.importorskip("toppra")
    import toppra.algorithm as algorithm
    import toppra.constraint as constraint
    import toppra.interpolator as interpolator

    import solver.timing

    class Pchip(interpolator.AbstractGeometricPath):
        def __init__(self, path):
            self._path = path

        def __call__(self, s, order=0):
            return self._path(s, order)

        dof = property(lambda self: self._path.points.shape[1])
        path_interval = property(lambda self: np.array([self._path.knots[0], self._path.knots[-1]]))
        waypoints = property(lambda self: (self._path.knots, self._path.points))

    calls = []
    original = solver.timing._time_optimal

    def recording(path, s, velocity, acceleration, grid, deadline, x_cap=None):
        result = original(path, s, velocity, acceleration, grid, deadline, x_cap)
        if x_cap is None:  # toppra has no per-gridpoint speed cap (timing's local slowdowns)
            calls.append((path, s, velocity, acceleration, grid, result))
        return result

    monkeypatch.setattr(solver.timing, "_time_optimal", recording)
    for mode in ("pinv", "hqp"):
        assert run({**example(name), "mode": mode}).status == "succeeded"
    assert calls
    for path, s, velocity, acceleration, grid, ours in calls:
        gridpoints = np.unique(np.concatenate([np.linspace(0.0, 1.0, grid), s[:: max(1, len(s) // grid)]]))
        limits = [constraint.JointVelocityConstraint(np.column_stack([-velocity, velocity])),
                  constraint.JointAccelerationConstraint(np.column_stack([-acceleration, acceleration]))]
        oracle_path = (Pchip(path) if isinstance(path, solver.timing.MonotonePath)
                       else toppra.SplineInterpolator(path.knots, path.points))
        theirs = algorithm.TOPPRA(limits, oracle_path, gridpoints=gridpoints,
                                  parametrizer="ParametrizeConstAccel").compute_trajectory(0.0, 0.0)
        assert (ours is None) == (theirs is None)
        if ours is not None:
            assert ours.duration == pytest.approx(theirs.duration, rel=5e-3)



def test_the_compiled_spline_is_scipys_not_a_knot_cubic_spline(rng):
    # SplinePath's own coefficients (the C2 system solved in compiled code) against scipy's
    # CubicSpline: values, first and second derivatives, inside and just beyond the knots,
    # for two knots (the line), three (the parabola) and up to forty, unevenly spaced.
    from scipy.interpolate import CubicSpline

    from solver.timing import SplinePath

    for count in [2, 3, 4, 5] + [int(k) for k in rng.integers(6, 40, 40)]:
        s = np.sort(np.concatenate([[0.0, 1.0], rng.uniform(0.001, 0.999, count - 2)]))
        if count > 2 and np.diff(s).min() < 1e-4:  # MIN_SPACING keeps knots apart
            continue
        points = np.cumsum(rng.normal(size=(count, 5)), axis=0)
        ours, theirs = SplinePath(s, points), CubicSpline(s, points, bc_type="not-a-knot", axis=0)
        at = np.concatenate([s, rng.uniform(-0.01, 1.01, 60)])
        for order in range(3):
            expected = theirs(at, order)
            assert np.abs(ours(at, order) - expected).max() <= 1e-9 * (1.0 + np.abs(expected).max())


def test_the_compiled_monotone_path_is_scipys_pchip_to_the_last_bit(rng):
    # MonotonePath's coefficients (PCHIP in compiled code, so that a plan imports no
    # scipy.interpolate: half a second of every start) against scipy's PchipInterpolator:
    # identical, for two knots (the line), three, and more; with flat pieces, sign changes,
    # monotone runs and the ends' shape rule reached.
    from scipy.interpolate import PchipInterpolator

    from solver.timing import MonotonePath

    for trial in range(200):
        count = [2, 3, 4][trial] if trial < 3 else int(rng.integers(2, 30))
        s = np.cumsum(rng.uniform(0.001, 1.0, count))
        points = rng.normal(size=(count, 4))
        points[rng.random(points.shape) < 0.2] = 0.0  # flat pieces, and zero secants
        if trial % 3 == 0:
            points = np.cumsum(np.abs(points), axis=0)  # monotone runs
        ours = MonotonePath(s, points).coefficients
        theirs = PchipInterpolator(s, points, axis=0).c
        assert ours.shape == theirs.shape and np.array_equal(ours, theirs), trial


def test_the_exact_range_check_of_a_spline_finds_the_extremes_scipy_finds(rng):
    # SplinePath.within against each coordinate's extremes from scipy's own root finder on the
    # derivative (PPoly.roots), plus the ends: bounds a hair outside pass, a hair inside fail.
    from scipy.interpolate import CubicSpline, PchipInterpolator

    from solver.timing import MonotonePath, SplinePath

    for trial in range(40):
        count = int(rng.integers(4, 30))
        s = np.sort(np.concatenate([[0.0, 1.0], rng.uniform(0, 1, count - 2)]))
        points = np.cumsum(rng.normal(scale=0.1, size=(count, 3)), axis=0)
        for ours, theirs in ((SplinePath, lambda y: CubicSpline(s, y, bc_type="not-a-knot")),
                             (MonotonePath, lambda y: PchipInterpolator(s, y))):
            path = ours(s, points)
            low, high = np.empty(3), np.empty(3)
            for j in range(3):
                spline = theirs(points[:, j])
                x = np.concatenate([[0.0, 1.0], spline.derivative().roots(extrapolate=False)])
                values = spline(x[np.isfinite(x)])
                low[j], high[j] = values.min(), values.max()
            assert path.within(low - 1e-12, high + 1e-12)
            j = trial % 3
            for bound in (high, low):
                tighter = bound.copy()
                tighter[j] += -1e-9 if bound is high else 1e-9
                assert not (path.within(low - 1e-12, tighter) if bound is high else path.within(tighter, high + 1e-12))
        # The PCHIP path never leaves the points' own range.
        assert MonotonePath(s, points).within(points.min(axis=0) - 1e-12, points.max(axis=0) + 1e-12)


@pytest.mark.parametrize("mode", ["pinv", "hqp"])
def test_a_move_comes_to_rest_at_each_waypoint(mode):
    """Each leg of a move is timed on its own, from rest to rest: each interior waypoint of
    the square lands on a sample with zero velocity and acceleration, and the samples keep
    moving in between (no spline bends the corner; the time-optimal square takes what its
    four legs take, not a smoothed whole)."""
    body = {**example("square_two_ur5"), "mode": mode, "secondary": {}}
    body["tasks"][0]["keep_speed"] = False
    trajectory = run(body)
    assert trajectory.status == "succeeded", trajectory.reason
    _, _, v, a = samples(trajectory)
    still = np.flatnonzero(~v[1:-1].any(axis=1) & ~a[1:-1].any(axis=1)) + 1
    assert len(still) == len(body["tasks"][0]["waypoints"]) - 1
    moving = np.setdiff1d(np.arange(1, len(v) - 1), still)
    assert np.abs(v[moving]).max(axis=1).min() > 0.0
