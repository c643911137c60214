"""What "succeeded" promises (API.md v1.1), each checked against an independent reference:
the commanded path rebuilt here with pinocchio's exponentials (not the verifier's code), the
returned samples read by forward kinematics, and the verifier's own pieces against closed
forms."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from conftest import pose
from in_process import ready_client
from planning import example, positions, relative_poses, run

from solver.verify import CommandedMove, CommandedScrew, PathTolerance, quintic_probe, rotation_logs

TOLERANCE = PathTolerance()  # the contract's default: 0.5 mm, 1 mrad


# -- the verifier's pieces against closed forms -----------------------------------------
def test_rotation_logs_match_pinocchio_including_near_a_half_turn(rng):
    axes = rng.normal(size=(50, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    angles = np.concatenate([rng.uniform(0, math.pi, 40), math.pi - np.logspace(-9, -3, 10)])
    R = np.array([pin.exp3(a * t) for a, t in zip(axes, angles)])
    expected = np.array([pin.log3(M) for M in R])
    assert np.abs(rotation_logs(R) - expected).max() <= 1e-6


def test_quintic_probe_reproduces_a_quintic_exactly():
    # The controller's interpolant is exact on a quintic given its p, v, a at the samples.
    c = np.array([0.3, -1.0, 0.5, 2.0, -0.7, 0.2])
    p = np.polynomial.Polynomial(c)
    times = np.array([0.0, 0.013, 0.02, 0.035])
    q, v, a = (np.column_stack([f(times), 2 * f(times)]) for f in (p, p.deriv(1), p.deriv(2)))
    t, Q, _ = quintic_probe(times, q, v, a, 0, 3, density=10)
    assert len(t) == 31 and np.all(np.diff(t) > 0)
    assert np.abs(Q[:, 0] - p(t)).max() <= 1e-12 and np.abs(Q[:, 1] - 2 * p(t)).max() <= 1e-12


def test_move_deviation_is_the_distance_to_the_polyline():
    start = pin.SE3(np.eye(3), np.zeros(3))
    corner = pin.SE3(pin.exp3(np.array([0.0, 0.0, 0.4])), np.array([0.1, 0.0, 0.0]))
    end = pin.SE3(corner.rotation, np.array([0.1, 0.1, 0.0]))
    path = CommandedMove(start, [corner, end])
    # On the first piece at s = 0.3, moved 0.2 mm off the line and tilted 0.4 mrad about x.
    R_on = pin.exp3(np.array([0.0, 0.0, 0.12]))
    samples = [
        (R_on, np.array([0.03, 0.0002, 0.0]), 2e-4, 0.0),
        (R_on @ pin.exp3(np.array([4e-4, 0.0, 0.0])), np.array([0.03, 0.0, 0.0]), 0.0, 4e-4),
        (corner.rotation, np.array([0.1, 0.05, 0.0003]), 3e-4, 0.0),  # second piece, off in z
    ]
    position, orientation = path.deviation(np.array([s[0] for s in samples]), np.array([s[1] for s in samples]), TOLERANCE)
    assert position == pytest.approx([s[2] for s in samples], abs=1e-9)
    assert orientation == pytest.approx([s[3] for s in samples], abs=1e-9)


def test_screw_deviation_is_zero_on_the_helix_and_the_tilt_off_it():
    start = pin.SE3(pin.exp3(np.array([0.2, 0.0, 0.0])), np.array([0.01, 0.0, 0.05]))
    axis, point, pitch, turns = np.array([0.0, 0.0, 1.0]), np.zeros(3), 0.002, 2.0
    path = CommandedScrew(start, axis, point, pitch, turns)
    # The helix by pinocchio's exponential of the screw twist [v; w] = [-w x point + lead w; w].
    twist = pin.Motion(np.cross(point, axis) + pitch / (2 * math.pi) * axis, axis)
    theta = np.linspace(0.0, 2 * math.pi * turns, 200)
    on = [pin.exp6(pin.Motion(twist.vector * t)) * start for t in theta]
    tilted = [pin.SE3(T.rotation @ pin.exp3(np.array([6e-4, 0.0, 0.0])), T.translation) for T in on]
    for poses, expected in ((on, 0.0), (tilted, 6e-4)):
        position, orientation = path.deviation(np.array([T.rotation for T in poses]),
                                               np.array([T.translation for T in poses]), TOLERANCE)
        assert position.max() <= 1e-9 and np.abs(orientation - expected).max() <= 1e-7


# -- the returned trajectories ----------------------------------------------------------
def helix(start: pin.SE3, task: dict):
    """T(theta) of a screw task, by the exponential of its twist (independent of solver/)."""
    axis = np.array([task["axis"][k] for k in "xyz"], float)
    axis /= np.linalg.norm(axis)
    point = np.array([task.get("point", {}).get(k, 0.0) for k in "xyz"])
    twist = np.concatenate([np.cross(point, axis) + task["pitch"] / (2 * math.pi) * axis, axis])
    return lambda theta: pin.exp6(pin.Motion(twist * theta)) * start, 2 * math.pi * task["turns"]


def distance_to_helix(T: pin.SE3, curve, total: float) -> tuple[float, float]:
    """Position and orientation distance of T from the helix at the best theta (dense grid,
    then a local refinement of max(position / tol, orientation / tol))."""
    def score(theta):
        H = curve(theta)
        position = np.linalg.norm(T.translation - H.translation)
        orientation = np.linalg.norm(pin.log3(H.rotation.T @ T.rotation))
        return max(position / TOLERANCE.position, orientation / TOLERANCE.orientation), position, orientation

    grid = np.linspace(min(0, total), max(0, total), int(abs(total) / 0.01) + 2)
    scores = np.array([score(th)[0] for th in grid])
    # Every local minimum of the grid (one per turn, where only the advance tells turns
    # apart), each refined.
    minima = [k for k in range(len(grid)) if scores[k] <= scores[max(k - 1, 0)] and scores[k] <= scores[min(k + 1, len(grid) - 1)]]
    results = []
    for k in minima:
        best = grid[k]
        for width in (0.01, 0.001, 0.0001):
            candidates = np.clip(best + np.linspace(-width, width, 21), min(0, total), max(0, total))
            best = min(candidates, key=lambda th: score(th)[0])
        results.append(score(best))
    return min(results)[1:]


def check_screw_samples(body: dict, trajectory, task_index: int) -> None:
    """Every returned sample of the screw segment lies on the helix within tolerance."""
    segment = next(s for s in trajectory.segments if s.task == task_index)
    poses = relative_poses(body, trajectory)
    curve, total = helix(poses[segment.start_index], body["tasks"][task_index])
    stride = max(3, (segment.end_index - segment.start_index) // 150)  # about 150 samples, the end included
    for k in sorted(set(range(segment.start_index, segment.end_index + 1, stride)) | {segment.end_index}):
        position, orientation = distance_to_helix(poses[k], curve, total)
        assert position <= TOLERANCE.position and orientation <= TOLERANCE.orientation, (k, position, orientation)


def test_returned_samples_lie_on_the_commanded_path_by_forward_kinematics():
    body = example("screw_nut_bolt")
    trajectory = run(body)
    assert trajectory.status == "succeeded"
    deviation = trajectory.metrics.max_path_deviation
    assert deviation.position <= TOLERANCE.position and deviation.orientation <= TOLERANCE.orientation
    check_screw_samples(body, trajectory, 1)
    # The move before it: a straight line from where it starts to its waypoint.
    poses = relative_poses(body, trajectory)
    move = trajectory.segments[0]
    a, b = poses[move.start_index].translation, np.array([body["tasks"][0]["waypoints"][0]["position"][k] for k in "xyz"])
    for T in poses[move.start_index : move.end_index + 1]:
        s = np.clip((T.translation - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
        assert np.linalg.norm(T.translation - (a + s * (b - a))) <= TOLERANCE.position


def ur5_screw_near_wrist_limit() -> dict:
    body = example("screw_nut_bolt")
    body.update(mode="hqp", secondary={})
    body["start"][11] = 2 * math.pi - 1.0  # the right wrist 1 rad from its upper limit
    body["tasks"][1]["turns"] = 1.0
    return body


def panda_screw_near_wrist_limit() -> dict:
    ready = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
    right = list(ready)
    right[6] = 2.8973 - 1.0  # the right wrist 1 rad from its upper limit
    return {"workcell": {"robots": [
        {"name": "left", "description": {"catalog": "panda"}, "tool": pose(z=0.1)},
        {"name": "right", "description": {"catalog": "panda"}, "base": pose(x=1.1, rz=math.pi), "tool": pose(z=0.1)}]},
        "start": ready + right, "mode": "hqp",
        "tasks": [{"type": "screw", "axis": {"x": 0, "y": 0, "z": 1}, "point": {"x": 0, "y": 0, "z": 0},
                   "pitch": 0.0015, "turns": 3.0}]}


@pytest.mark.parametrize("make", [ur5_screw_near_wrist_limit, panda_screw_near_wrist_limit], ids=["ur5", "panda"])
def test_screw_at_a_wrist_limit_succeeds_on_the_helix_or_fails_with_a_checked_prefix(make):
    body = make()
    trajectory = run(body)
    screw_task = len(body["tasks"]) - 1
    q = positions(trajectory)
    v = np.array([p.velocities for p in trajectory.points])
    upper = 2 * math.pi if "ur5" in str(body["workcell"]) else 2.8973
    assert q[:, -1].max() <= upper + 1e-9  # hqp: the wrist never passes its limit
    assert not v[-1].any()  # what is returned ends at rest
    if trajectory.status == "failed":
        failure = trajectory.failure
        assert failure.task == screw_task and failure.kind in {"joint_limits", "tracking", "stalled"}
        assert failure.time == pytest.approx(trajectory.points[-1].time_from_start)
        assert not trajectory.segments[-1].converged
    check_screw_samples(body, trajectory, screw_task)  # never samples off the helix
    deviation = trajectory.metrics.max_path_deviation
    assert deviation.position <= TOLERANCE.position and deviation.orientation <= TOLERANCE.orientation


def goal_of(body: dict, task_index: int, start: pin.SE3) -> pin.SE3:
    task = body["tasks"][task_index]
    if task["type"] == "screw":
        curve, total = helix(start, task)
        return curve(total)
    target = task["target"] if task["type"] == "approach" else task["waypoints"][-1]
    o = target.get("orientation", {"x": 0, "y": 0, "z": 0, "w": 1})
    p = target.get("position", {})
    return pin.SE3(pin.Quaternion(o["w"], o["x"], o["y"], o["z"]).normalized().toRotationMatrix(),
                   np.array([p.get(k, 0.0) for k in "xyz"]))


@pytest.mark.parametrize("name", ["square_two_ur5", "screw_nut_bolt", "reversal_then_mate"])
@pytest.mark.parametrize("mode", ["pinv", "hqp"])
def test_each_task_ends_on_a_sample_at_rest_at_its_goal(name, mode):
    body = example(name)
    body["mode"] = mode
    trajectory = run(body)
    assert trajectory.status == "succeeded", trajectory.reason
    poses = relative_poses(body, trajectory)
    tolerances = body.get("tolerances", {})
    for segment in trajectory.segments:
        end = trajectory.points[segment.end_index]
        assert not any(end.velocities)
        goal = goal_of(body, segment.task, poses[segment.start_index])
        error = pin.log6(goal.actInv(poses[segment.end_index])).vector
        assert np.linalg.norm(poses[segment.end_index].translation - goal.translation) <= tolerances.get("position", 1e-4) * 1.001
        assert np.linalg.norm(error[3:]) <= tolerances.get("orientation", 1e-3) * 1.001


@pytest.fixture(scope="module")
def client():
    from service.app import create_app
    from service.settings import Settings

    # A deadline far beyond these plans on a busy machine: the tests are about the answers
    # (a 504 at the default 30 s was hit beside a CPU load and a second install).
    with ready_client(create_app(Settings.from_env().model_copy(update={"deadline": 600.0}))) as c:
        yield c


@pytest.mark.parametrize("backend", ["proxqp", "osqp", "daqp"])
def test_the_same_request_gives_the_same_points_on_every_backend(client, backend):
    body = example("reversal_then_mate")
    body.update(mode="hqp", solver=backend)
    answers = [client.post("/v1/plan", json=body) for _ in range(2)]
    assert all(a.status_code == 200 for a in answers), [a.text[:300] for a in answers]
    points = [a.json()["points"] for a in answers]
    assert points[0] == points[1]


def sphere_clearance(body: dict, trajectory, center: np.ndarray, radius: float) -> np.ndarray:
    """Per sample: the least distance from the sphere to any capsule of either arm (links
    from joint to joint, the last to the flange, and flange to tool), by pinocchio's forward
    kinematics and the point-to-segment distance (no coal)."""
    from conftest import build
    from planning import point_to_segment

    workcell = build(body["workcell"])
    model, data = workcell.model, workcell.data
    link_radius = 0.05  # the examples' link_radius
    out = []
    for q in positions(trajectory):
        pin.framesForwardKinematics(model, data, q)
        gaps = []
        for arm, ids in enumerate(workcell.arm_joint_ids):
            points = [data.oMi[j].translation for j in ids]
            points += [data.oMf[model.getFrameId(f"{workcell.arms[arm].name}/flange")].translation, data.oMf[workcell.tool_frame_ids[arm]].translation]
            gaps += [point_to_segment(center, a, b) - link_radius - radius for a, b in zip(points[:-1], points[1:])]
        out.append(min(gaps))
    return np.array(out)


@pytest.mark.parametrize("mode", ["pinv", "hqp"])
def test_a_plan_through_an_obstacle_fails_as_a_collision_and_returns_only_clear_samples(mode):
    body = example("square_two_ur5")
    body.update(mode=mode, secondary={})
    free = run(body)
    center, radius = np.array([0.3658, -0.0277, 0.4184]), 0.005  # where tool 1 passes mid-square
    assert sphere_clearance(body, free, center, radius).min() < -0.01  # without it, the arms go through
    body["workcell"]["obstacles"] = [{"type": "sphere", "center": dict(zip("xyz", center.tolist())), "radius": radius}]
    trajectory = run(body)
    assert trajectory.status == "failed" and trajectory.failure.kind == "collision" and trajectory.failure.task == 0
    assert sphere_clearance(body, trajectory, center, radius).min() >= 0.0
    assert not any(trajectory.points[-1].velocities)


def test_the_verifier_names_a_limit_crossed_between_samples_and_a_rate_past_its_limit():
    from conftest import build, two_ur5_workcell_dict

    from solver.clearance import Clearance
    from solver.verify import CheckedSegment, CommandedGoal, Verifier

    workcell = build(two_ur5_workcell_dict())
    times = np.linspace(0.0, 1.0, 11)
    q = np.tile(np.array([0.0, -1.5, 1.5, -1.5, -1.5, 0.0] * 2), (11, 1))
    v, a = np.zeros_like(q), np.zeros_like(q)
    upper = workcell.upper[11]
    # The right wrist arrives on its upper limit at rest at sample 5 with a reported mean
    # acceleration that makes the quintic swing 1 mm past it between samples 4 and 5.
    q[5:, 11] = upper
    q[:5, 11] = upper - 0.001
    a[4, 11] = 3.0
    segment = [CheckedSegment(0, 0, 10, CommandedGoal(pin.SE3.Identity()), complete=False)]
    limits = Verifier(workcell, Clearance(workcell, []), TOLERANCE, (1e-4, 1e-3), hard_position_limits=True,
                      velocity_limit=workcell.velocity_limit, acceleration_limit=workcell.acceleration_limit)
    verdict = limits.check(times, q, v, a, segment)
    assert verdict.violation.kind == "joint_limits" and "right/wrist_3_joint" in verdict.violation.detail
    assert 0.4 < verdict.violation.time < 0.5  # between the samples, where no sample shows it
    assert verdict.max_joint_limit_violation == 0.0  # the samples themselves are within
    # pinv mode promises no position limits; a velocity past its limit is refused in both
    # (accelerations unbounded here: the spike's own quintic swing would be refused first).
    pinv = Verifier(workcell, Clearance(workcell, []), TOLERANCE, (1e-4, 1e-3), hard_position_limits=False,
                    velocity_limit=workcell.velocity_limit, acceleration_limit=np.full(workcell.dof, 1e12))
    assert pinv.check(times, q, v, np.zeros_like(a), segment).violation is None
    v[7, 2] = workcell.velocity_limit[2] * 1.01
    violation = pinv.check(times, q, v, np.zeros_like(a), segment).violation
    # The controller's quintic rises to the sample's velocity: past the limit just before it.
    assert violation.kind == "joint_limits" and "left/elbow_joint velocity" in violation.detail
    assert times[6] < violation.time <= times[7]
