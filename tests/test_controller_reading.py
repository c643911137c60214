"""Controller-ready timing (API.md v1.2), checked the way a controller reads a trajectory:
the quintic through each interval's positions, velocities and accelerations, at 1 kHz.
Oracles: scipy's BPoly.from_derivatives for the quintic, ruckig for the time-optimal
jerk-limited motion along a line, finite differences of 1 kHz commands (as libfranka does)
for Franka's published limits."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import BPoly

import schemas
from planning import example, positions, run
from solver.convert import workcell_from_schema
from solver.errors import InvalidInput
from solver.quintic import worst_rates
from solver.timing import Limits, SegmentPath, sample, time_segment

# Franka's published joint limits (Franka Control Interface documentation).
FRANKA_VELOCITY = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
FRANKA_ACCELERATION = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
FRANKA_JERK = 7500.0


def samples(trajectory):
    t = np.array([p.time_from_start for p in trajectory.points])
    v = np.array([p.velocities for p in trajectory.points])
    a = np.array([p.accelerations for p in trajectory.points])
    return t, positions(trajectory), v, a


def quintic_commands(t, q, v, a, rate=1000.0, hold=0.01):
    """1 kHz position commands through scipy's quintic Hermite of the samples, holding the
    first and last sample for `hold` s either side (the arm at rest before and after)."""
    probe = np.arange(0.0, t[-1], 1.0 / rate)
    columns = [
        BPoly.from_derivatives(t, np.stack([q[:, j], v[:, j], a[:, j]], axis=1))(probe)
        for j in range(q.shape[1])
    ]
    commands = np.array(columns).T
    held = int(round(hold * rate))
    return np.vstack([np.repeat(q[:1], held, axis=0), commands, np.repeat(q[-1:], held, axis=0)])


def test_the_reading_is_scipys_quintic_hermite(rng):
    """solver/quintic.py's rates against scipy's piecewise quintic through the same samples
    (uneven intervals, as a segment's last one is), read 2,000 times per interval: the
    acceleration and jerk maxima are exact (the reading finds each interval's extremes), the
    velocity is read at 1 kHz (within what a controller's clock phase can add)."""
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.005, 0.015, 40))])
    q, v, a = (rng.normal(scale=s, size=(41, 3)) for s in (1.0, 0.5, 5.0))
    limits = np.array([1.0, 2.0, 3.0])
    rates = worst_rates(times, q, v, a, limits, limits, limits)
    u = np.clip(np.linspace(0.0, 1.0, 2001), 1e-12, 1.0 - 1e-12)  # inside: the jerk jumps at samples
    probe = (times[:-1, None] + np.diff(times)[:, None] * u).ravel()
    for j in range(3):
        poly = BPoly.from_derivatives(times, np.stack([q[:, j], v[:, j], a[:, j]], axis=1))
        dense = [np.abs(poly.derivative(order)(probe)).max() / limits[j] for order in (1, 2, 3)]
        assert rates.acceleration[j] == pytest.approx(dense[1], rel=1e-6)
        assert rates.jerk[j] == pytest.approx(dense[2], rel=1e-6)
        assert dense[0] * (1.0 - 1e-2) <= rates.velocity[j] <= dense[0] * (1.0 + 1e-9)


@pytest.mark.parametrize("mode", ["pinv", "hqp"])
def test_the_panda_pairs_plans_pass_a_libfranka_style_check(mode):
    """1 kHz commands from the quintic, their finite-difference velocity, acceleration and
    jerk (from rest before the start to rest after the end) within Franka's published
    limits: what libfranka's motion generators check before they move the arm."""
    trajectory = run({**example("approach_screw_two_panda"), "mode": mode})
    assert trajectory.status == "succeeded", trajectory.reason
    commands = quintic_commands(*samples(trajectory))
    dt = 1e-3
    velocity = np.diff(commands, axis=0) / dt
    acceleration = np.diff(velocity, axis=0) / dt
    jerk = np.diff(acceleration, axis=0) / dt
    for arm in (slice(0, 7), slice(7, 14)):
        assert np.abs(velocity[:, arm]).max(axis=0) == pytest.approx(np.abs(velocity[:, arm]).max(axis=0))
        assert np.all(np.abs(velocity[:, arm]) <= FRANKA_VELOCITY * 1.001)
        assert np.all(np.abs(acceleration[:, arm]) <= FRANKA_ACCELERATION * 1.001)
        assert np.all(np.abs(jerk[:, arm]) <= FRANKA_JERK * 1.001)


def test_every_segment_starts_and_ends_at_rest_with_zero_acceleration():
    trajectory = run(example("approach_screw_two_panda"))
    _, _, v, a = samples(trajectory)
    for segment in trajectory.segments:
        for k in (segment.start_index, segment.end_index):
            assert not v[k].any() and not a[k].any()


@pytest.mark.parametrize("mode", ["pinv", "hqp"])
def test_the_square_runs_at_its_linear_speed(mode):
    """The default move keeps its speeds: each leg of the 0.1 m square, waypoint to waypoint
    (each at rest on a sample), takes its length over linear_speed within 5%."""
    body = {**example("square_two_ur5"), "mode": mode}
    trajectory = run(body)
    assert trajectory.status == "succeeded" and not trajectory.warnings, trajectory.warnings
    t, q, v, _ = samples(trajectory)
    workcell = workcell_from_schema(schemas.Workcell.model_validate(body["workcell"]))
    rests = [k for k in range(len(t)) if not v[k].any()]
    assert len(rests) == len(body["tasks"][0]["waypoints"]) + 1
    speed = body["tasks"][0]["linear_speed"]
    for first, last in zip(rests[:-1], rests[1:]):
        ends = [workcell.tool_poses(q[k]) for k in (first, last)]
        relative = [T1.actInv(T2).translation for T1, T2 in ends]
        mean = np.linalg.norm(relative[1] - relative[0]) / (t[last] - t[first])
        assert mean == pytest.approx(speed, rel=0.05)


def test_keep_speed_false_is_as_fast_as_the_limits_allow():
    body = example("square_two_ur5")
    body["tasks"][0]["keep_speed"] = False
    assert run(body).metrics.duration < 0.3 * run(example("square_two_ur5")).metrics.duration


def _line(delta: np.ndarray, count: int = 200) -> SegmentPath:
    s = np.linspace(0.0, 1.0, count)
    return SegmentPath(s[:, None] * delta[None, :], s.copy())


def _ruckig_line_duration(delta, velocity, acceleration, jerk) -> float:
    """The time-optimal rest-to-rest motion along q0 + s delta under the joints' boxes: in s,
    whose bounds are the tightest joint's (ruckig, one degree of freedom)."""
    ruckig = pytest.importorskip("ruckig")
    moving = np.abs(delta) > 0.0
    bounds = [float(np.min(limit[moving] / np.abs(delta[moving]))) for limit in (velocity, acceleration, jerk)]
    parameters = ruckig.InputParameter(1)
    parameters.current_position, parameters.target_position = [0.0], [1.0]
    parameters.max_velocity, parameters.max_acceleration, parameters.max_jerk = ([b] for b in bounds)
    trajectory = ruckig.Trajectory(1)
    assert ruckig.Ruckig(1).calculate(parameters, trajectory) == ruckig.Result.Working
    return trajectory.duration


@pytest.mark.parametrize("jerk", [7500.0, 500.0, 50.0])
@pytest.mark.parametrize("length", [0.05, 0.5, 2.0])
def test_a_line_is_timed_near_ruckigs_jerk_limited_optimum(length, jerk):
    """Along a straight joint-space line the time-optimal jerk-limited motion is ruckig's:
    the timing never beats it (its samples keep every limit on the controller's reading, read
    here by scipy), and stays within 1.3x of it."""
    delta = length * np.array([1.0, -0.6, 0.3, 0.0, 0.8, -0.2, 0.5])
    velocity, acceleration = FRANKA_VELOCITY, FRANKA_ACCELERATION
    jerks = np.full(7, jerk)
    piece = time_segment(
        _line(delta), Limits(velocity, acceleration, jerks), 0.01, np.full(7, -10.0), np.full(7, 10.0)
    )
    optimum = _ruckig_line_duration(delta, velocity, acceleration, jerks)
    assert optimum * (1.0 - 1e-6) <= piece.duration <= 1.3 * optimum
    timed = sample([piece], 7, 0.01)
    commands = quintic_commands(timed.times, timed.positions, timed.velocities, timed.accelerations)
    dt = 1e-3
    fd = [np.diff(commands, axis=0) / dt]
    for _ in range(2):
        fd.append(np.diff(fd[-1], axis=0) / dt)
    for values, limit in zip(fd, (velocity, acceleration, jerks)):
        assert np.all(np.abs(values) <= limit * 1.002)


def test_jerk_limits_bind_and_are_kept():
    """A UR5 pair has no jerk limit; given one, its plans keep it on the controller's
    reading, and take longer."""
    body = example("square_two_ur5")
    body["tasks"][0]["keep_speed"] = False
    free = run(body)
    body["timing"] = {"jerk_limits": 40.0, "limits": [{"joint": "left/elbow_joint", "jerk": 20.0}]}
    limited = run(body)
    assert limited.status == "succeeded", limited.reason
    assert limited.metrics.duration > 1.2 * free.metrics.duration
    t, q, v, a = samples(limited)
    jerk = np.full(q.shape[1], 40.0)
    jerk[limited.joint_names.index("left/elbow_joint")] = 20.0
    workcell = workcell_from_schema(schemas.Workcell.model_validate(body["workcell"]))
    for j in range(q.shape[1]):
        poly = BPoly.from_derivatives(t, np.stack([q[:, j], v[:, j], a[:, j]], axis=1))
        probe = np.arange(0.0, t[-1], 1e-3)
        assert np.abs(poly.derivative(3)(probe)).max() <= jerk[j] * 1.001
        assert np.abs(poly.derivative(2)(probe)).max() <= workcell.acceleration_limit[j] * 1.001


def test_jerk_limits_are_one_value_or_one_per_joint():
    body = example("square_two_ur5")
    body["timing"] = {"jerk_limits": [100.0] * 5}
    with pytest.raises(InvalidInput) as error:
        run(body)
    assert error.value.loc == ("timing", "jerk_limits") and "expected 1 or 12 values" in str(error.value)
    body["timing"] = {"jerk_limits": -1.0}
    with pytest.raises(Exception, match="jerk_limits"):
        run(body)


def test_the_catalog_panda_has_frankas_jerk_limit():
    workcell = workcell_from_schema(
        schemas.Workcell.model_validate(example("approach_screw_two_panda")["workcell"])
    )
    assert np.all(workcell.jerk_limit == FRANKA_JERK)
    ur = workcell_from_schema(schemas.Workcell.model_validate(example("square_two_ur5")["workcell"]))
    assert np.all(np.isinf(ur.jerk_limit))


def test_the_verifier_refuses_a_jerk_past_its_limit():
    """Samples whose quintic jerks past a given limit fail joint_limits, named."""
    from conftest import build, two_ur5_workcell_dict

    from solver.clearance import Clearance
    from solver.verify import CheckedSegment, CommandedGoal, PathTolerance, Verifier

    workcell = build(two_ur5_workcell_dict())
    times = np.linspace(0.0, 1.0, 101)
    q = np.tile(np.array([0.0, -1.5, 1.5, -1.5, -1.5, 0.0] * 2), (101, 1))
    v, a = np.zeros_like(q), np.zeros_like(q)
    a[50, 3] = 0.5  # one sample's acceleration: jerk ~ 0.5 / 0.01 * 6 between its neighbours
    segment = [CheckedSegment(0, 0, 100, CommandedGoal(workcell.tool_poses(q[0])[0].actInv(workcell.tool_poses(q[0])[1])), complete=False)]

    def verdict(jerk: float):
        verifier = Verifier(workcell, Clearance(workcell, []), PathTolerance(1.0, 1.0), (1.0, 1.0),
                            hard_position_limits=False, velocity_limit=workcell.velocity_limit,
                            acceleration_limit=workcell.acceleration_limit, jerk_limit=np.full(12, jerk))
        return verifier.check(times, q, v, a, segment)

    assert verdict(1e4).violation is None
    violation = verdict(100.0).violation
    assert violation.kind == "joint_limits" and "left/wrist_1_joint jerk" in violation.detail
    assert times[49] <= violation.time <= times[51]
