"""Every task's rows against central finite differences on the two-UR5 workcell, in the spirit
of mink's `check_jacobian_finite_diff`: J is the derivative of the quantity whose rate the task
commands (forward kinematics by pinocchio, log maps by scipy, distances asked of coal
directly), and the rates z against their formulas or the motion they cause."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from conftest import (
    build,
    close_arm_configurations,
    coal_distance,
    random_positions,
    two_ur5_workcell_dict,
)
from solver.clearance import Clearance, obstacle_body
from solver.step import Nearby, StepState
from solver.tasks import (
    SECONDARY,
    AbsoluteOrientation,
    AbsolutePose,
    ArmClearance,
    Damping,
    JointLimitAvoidance,
    ObstacleAvoidance,
    Pointing,
    Posture,
    Priority,
    RelativeDistance,
    RelativePose,
    RelativePosition,
)

STEP = 1e-6  # rad, for forward kinematics
DISTANCE_STEP = 1e-5  # rad, for coal's distances (exact to ~1e-12 on capsules and spheres)
ATOL = 1e-6
CONFIGURATIONS = 4


@pytest.fixture(scope="module")
def workcell():
    cell = two_ur5_workcell_dict()
    for robot in cell["robots"]:
        robot["collision"] = "capsules"  # these tests hold rows to the capsule model's distances
    return build(cell)


# --- the harness --------------------------------------------------------------------------


def log3(R: np.ndarray) -> np.ndarray:
    """The rotation vector of R, by scipy (not pinocchio)."""
    return Rotation.from_matrix(R).as_rotvec()


def fd_jacobian(quantity, q: np.ndarray, step: float = STEP) -> np.ndarray:
    """Central differences of quantity(q) -> list of parts: column k stacks, per part,
    (x(q + h e_k) - x(q - h e_k)) / 2h for a vector, log3(R(q + h e_k) R(q - h e_k)^T) / 2h
    for a 3x3 rotation (the angular velocity in the frame R is expressed in)."""
    columns = []
    for k in range(q.size):
        e = np.zeros_like(q)
        e[k] = step
        plus, minus = quantity(q + e), quantity(q - e)
        column = [
            log3(a @ b.T) / (2 * step) if np.ndim(a) == 2 else (np.asarray(a) - b) / (2 * step)
            for a, b in zip(plus, minus)
        ]
        columns.append(np.concatenate([np.atleast_1d(c) for c in column]))
    return np.column_stack(columns)


def fd_rate(scalar, q: np.ndarray, dq: np.ndarray, step: float = STEP) -> float:
    """d scalar(q + t dq) / dt at t = 0, by central differences."""
    return (scalar(q + step * dq) - scalar(q - step * dq)) / (2 * step)


def check_jacobian_finite_diff(J: np.ndarray, quantity, q: np.ndarray, step=STEP, atol=ATOL):
    fd = fd_jacobian(quantity, q, step)
    assert J.shape == fd.shape
    np.testing.assert_allclose(J, fd, rtol=0.0, atol=atol)


def tool_poses(workcell, q: np.ndarray) -> list[np.ndarray]:
    """The tools' world poses (4x4) by pinocchio's frame forward kinematics."""
    model, data = workcell.model, workcell.data
    pin.framesForwardKinematics(model, data, q)
    return [data.oMf[f].homogeneous.copy() for f in workcell.tool_frame_ids]


def relative_pose(workcell, q: np.ndarray) -> np.ndarray:
    """T_R = T_tool1^-1 T_tool2 (4x4), inverted by numpy."""
    T1, T2 = tool_poses(workcell, q)
    return np.linalg.inv(T1) @ T2


def state_at(workcell, q, clearance: Clearance | None = None, within: float = 0.5) -> StepState:
    if clearance is None:
        return StepState(workcell, q, np.zeros(workcell.dof))
    return StepState(
        workcell,
        q,
        np.zeros(workcell.dof),
        lambda: Nearby(*clearance.evaluate(within=within)),
        [b.joint_id for b in clearance.links],
    )


def rows_now(task, state):
    """The task's rows, copied before anything else moves the shared pinocchio data."""
    rows = task.rows(state)
    return None if rows is None else (np.array(rows[0], copy=True), np.array(rows[1], copy=True))


def random_pose(rng, near: np.ndarray, spread: float = 0.2) -> pin.SE3:
    return pin.SE3(
        Rotation.from_rotvec(rng.normal(size=3) * 0.8).as_matrix(),
        near[:3, 3] + rng.normal(size=3) * spread,
    )


# --- levels ----------------------------------------------------------------------------------


def test_levels_and_names_are_the_documented_ones(workcell):
    """Each task's level and name as the task docstrings and docs/choices.md give them: primary levels
    RELATIVE / RELATIVE_POSITION, absolute constraints ABSOLUTE (= SECONDARY), clearance,
    limits and posture on one level, damping last."""
    q0 = np.zeros(workcell.dof)
    expected = [
        (RelativePose(np.zeros(6), np.zeros(6)), Priority.RELATIVE, "relative"),
        (RelativeDistance(np.zeros(4)), Priority.RELATIVE, "relative_distance"),
        (RelativePosition(np.zeros(3)), Priority.RELATIVE_POSITION, "relative_position"),
        (AbsolutePose(1, pin.SE3.Identity()), Priority.ABSOLUTE, "absolute_pose/1"),
        (AbsoluteOrientation(0, np.eye(3)), Priority.ABSOLUTE, "absolute_orientation/0"),
        (Pointing(0, np.eye(3)[2], np.eye(3)[0]), Priority.ABSOLUTE, "pointing/0"),
        (ObstacleAvoidance(), Priority.CLEARANCE_LIMITS_POSTURE, "obstacle"),
        (ArmClearance(), Priority.CLEARANCE_LIMITS_POSTURE, "arms"),
        (JointLimitAvoidance(), Priority.CLEARANCE_LIMITS_POSTURE, "joint_limits"),
        (Posture(q0), Priority.CLEARANCE_LIMITS_POSTURE, "posture"),
        (Damping(workcell.dof), Priority.DAMPING, "damping"),
    ]
    for task, level, name in expected:
        assert (task.level, task.name) == (level, name)
    assert [int(p) for p in Priority] == [0, 1, 2, 3, 4]
    assert SECONDARY == Priority.ABSOLUTE


# --- relative tasks -------------------------------------------------------------------------


def test_relative_pose_rows_are_the_derivative_of_T_R(workcell, rng):
    """RelativePose's J is d T_R / dq: p_R's derivative and log3(R_R(q+) R_R(q-)^T) / 2h, both
    in tool 1's frame; z = time_scale feedforward + feedback."""
    for _ in range(CONFIGURATIONS):
        q = random_positions(workcell, rng)
        ff, fb = rng.normal(size=6), rng.normal(size=6)
        task = RelativePose(ff, fb, time_scale=0.4)
        J, z = rows_now(task, state_at(workcell, q))
        check_jacobian_finite_diff(
            J, lambda x: [relative_pose(workcell, x)[:3, 3], relative_pose(workcell, x)[:3, :3]], q
        )
        np.testing.assert_allclose(z, 0.4 * ff + fb, rtol=0, atol=1e-15)


def test_relative_distance_rows_are_the_derivative_of_the_separation(workcell, rng):
    """RelativeDistance: row 0 is d |p_R| / dq, rows 1-3 the relative angular velocity in tool
    1's frame; z is the commanded [d_dot; w]."""
    for _ in range(CONFIGURATIONS):
        q = random_positions(workcell, rng)
        rates = rng.normal(size=4)
        J, z = rows_now(RelativeDistance(rates), state_at(workcell, q))

        def separation(x):
            T = relative_pose(workcell, x)
            return [np.linalg.norm(T[:3, 3]), T[:3, :3]]

        check_jacobian_finite_diff(J, separation, q)
        np.testing.assert_array_equal(z, rates)


def test_relative_position_rows_are_the_derivative_of_p_R(workcell, rng):
    """RelativePosition: J = d p_R / dq (tool 1's frame); z is the commanded v_R."""
    for _ in range(CONFIGURATIONS):
        q = random_positions(workcell, rng)
        linear = rng.normal(size=3)
        J, z = rows_now(RelativePosition(linear), state_at(workcell, q))
        check_jacobian_finite_diff(J, lambda x: [relative_pose(workcell, x)[:3, 3]], q)
        np.testing.assert_array_equal(z, linear)


# --- absolute tasks -------------------------------------------------------------------------


@pytest.mark.parametrize("arm", [0, 1])
def test_absolute_pose_rows_rates_and_closed_loop(workcell, rng, arm):
    """AbsolutePose: J is the world-frame (LOCAL_WORLD_ALIGNED) tool velocity by FD of the
    tool pose; z = gain [p_t - p; log3(R_t R^T)] with scipy's log; along qdot = pinv(J) z the
    error [p_t - p; log3(R_t R^T)] shrinks at exactly -z (FD)."""
    for _ in range(CONFIGURATIONS):
        q = random_positions(workcell, rng)
        T = tool_poses(workcell, q)[arm]
        target = random_pose(rng, T)
        task = AbsolutePose(arm, target, gain=3.0)
        J, z = rows_now(task, state_at(workcell, q))

        def pose(x):
            T_x = tool_poses(workcell, x)[arm]
            return [T_x[:3, 3], T_x[:3, :3]]

        check_jacobian_finite_diff(J, pose, q)
        np.testing.assert_allclose(J[:, workcell.arm_slices[1 - arm]], 0.0, atol=0.0)

        def error(x, target=target):
            T_x = tool_poses(workcell, x)[arm]
            return np.concatenate(
                [target.translation - T_x[:3, 3], log3(target.rotation @ T_x[:3, :3].T)]
            )

        np.testing.assert_allclose(z, 3.0 * error(q), rtol=0, atol=1e-9)
        qdot = np.linalg.pinv(J) @ z
        np.testing.assert_allclose(fd_rate(error, q, qdot), -z, rtol=0, atol=ATOL)


@pytest.mark.parametrize("arm", [0, 1])
def test_absolute_orientation_rows_rates_and_closed_loop(workcell, rng, arm):
    """AbsoluteOrientation: J is the world angular velocity rows (FD of R); z = gain
    log3(R_t R^T) (scipy); along pinv(J) z the rotation error shrinks at -z."""
    for _ in range(CONFIGURATIONS):
        q = random_positions(workcell, rng)
        target = Rotation.random(random_state=rng).as_matrix()
        J, z = rows_now(AbsoluteOrientation(arm, target), state_at(workcell, q))
        check_jacobian_finite_diff(J, lambda x: [tool_poses(workcell, x)[arm][:3, :3]], q)

        def error(x, target=target):
            return log3(target @ tool_poses(workcell, x)[arm][:3, :3].T)

        np.testing.assert_allclose(z, 10.0 * error(q), rtol=0, atol=1e-9)
        if np.linalg.norm(error(q)) < math.pi - 0.1:  # the log map is smooth there
            qdot = np.linalg.pinv(J) @ z
            np.testing.assert_allclose(fd_rate(error, q, qdot), -z, rtol=0, atol=ATOL)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _axis_angle(u: np.ndarray, w: np.ndarray) -> float:
    return math.atan2(np.linalg.norm(np.cross(u, w)), u @ w)


@pytest.mark.parametrize("arm", [0, 1])
def test_pointing_rows_are_b_k_dot_w_and_the_rates_close_the_angle(workcell, rng, arm):
    """Pointing: the rows are b_k^T J_w for an orthonormal pair b_1, b_2 perpendicular to the
    tool axis u = R a (b_k recovered from the rows and the FD angular Jacobian); J @ dq gives
    b_k . w, which predicts the FD change of u (u_dot = w x u); along qdot = pinv(J) z the
    angle between u and world_axis falls at -gain angle (FD)."""
    checked = 0
    while checked < CONFIGURATIONS:
        q = random_positions(workcell, rng)
        axis, world_axis = _unit(rng.normal(size=3)), _unit(rng.normal(size=3))
        R = tool_poses(workcell, q)[arm][:3, :3]
        u = R @ axis
        if not 0.2 < _axis_angle(u, world_axis) < math.pi - 0.2:
            continue
        checked += 1
        task = Pointing(arm, axis, world_axis, gain=2.0)
        J, z = rows_now(task, state_at(workcell, q))
        J_w = fd_jacobian(lambda x: [tool_poses(workcell, x)[arm][:3, :3]], q)
        B = (J @ np.linalg.pinv(J_w)).T  # 3x2: the rows' b_k
        np.testing.assert_allclose(B.T @ J_w, J, rtol=0, atol=ATOL)  # rows lie in J_w's span
        np.testing.assert_allclose(B.T @ B, np.eye(2), rtol=0, atol=ATOL)
        np.testing.assert_allclose(B.T @ u, 0.0, rtol=0, atol=ATOL)
        for _ in range(3):
            dq = rng.normal(size=workcell.dof)
            R_plus, R_minus = (tool_poses(workcell, q + t * dq)[arm][:3, :3] for t in (STEP, -STEP))
            w = log3(R_plus @ R_minus.T) / (2 * STEP)  # world angular velocity along dq
            np.testing.assert_allclose(J @ dq, B.T @ w, rtol=0, atol=ATOL * 10)
            u_dot = fd_rate(lambda x, a=axis: tool_poses(workcell, x)[arm][:3, :3] @ a, q, dq)
            np.testing.assert_allclose(np.cross(B @ (J @ dq), u), u_dot, rtol=0, atol=ATOL * 10)

        def angle(x, axis=axis, world_axis=world_axis):
            return _axis_angle(tool_poses(workcell, x)[arm][:3, :3] @ axis, world_axis)

        rate = fd_rate(angle, q, np.linalg.pinv(J) @ z)
        assert rate < 0.0
        assert rate == pytest.approx(-2.0 * angle(q), abs=ATOL)


# --- clearance tasks -----------------------------------------------------------------------


def link_segments(workcell, clearance: Clearance) -> list[tuple[np.ndarray, np.ndarray]]:
    """World end points of each clearance body's segment (data.oMi must be at q)."""
    out = []
    for body in clearance.links:
        M = workcell.data.oMi[body.joint_id] * body.local
        half = M.rotation[:, 2] * body.half_length
        out.append((M.translation - half, M.translation + half))
    return out


def spheres_beside_links(workcell, q, rng, count=3) -> list:
    """Spheres of radius 5 cm beside random non-hand links at q, 3 to 15 cm clear of them."""
    pin.forwardKinematics(workcell.model, workcell.data, q)
    bare = Clearance(workcell, [])
    segments = link_segments(workcell, bare)
    candidates = [i for i, b in enumerate(bare.links) if not b.hand and b.half_length > 0.04]
    bodies = []
    for link in rng.choice(candidates, count, replace=False):
        a, b = segments[link]
        side = rng.normal(size=3)
        side = _unit(side - (side @ _unit(b - a)) * _unit(b - a))
        gap = rng.uniform(0.03, 0.15)
        center = a + rng.uniform(0.3, 0.7) * (b - a) + side * (bare.links[link].radius + 0.05 + gap)
        bodies.append(obstacle_body("sphere", {"center": center, "radius": 0.05}))
    return bodies


def point_on_joint(workcell, joint_id: int, world_point: np.ndarray, q: np.ndarray):
    """The world point fixed on joint `joint_id`'s link at q, as a function of x."""
    pin.forwardKinematics(workcell.model, workcell.data, q)
    local = workcell.data.oMi[joint_id].actInv(world_point)

    def moved(x):
        pin.forwardKinematics(workcell.model, workcell.data, x)
        return [workcell.data.oMi[joint_id].act(local)]

    return moved


def test_obstacle_avoidance_blocks_are_jacobians_of_closest_points_and_push_away(workcell, rng):
    """ObstacleAvoidance: one 3-row block per link within the influence distance (in the
    order the links first appear among the pairs), each the FD Jacobian of the link's nearest
    closest point held fixed on the link (oMi[joint]); for a link near one obstacle the push
    z = min(gain (1/d - 1/influence), cap) along -n, and (where the block has full rank) along
    pinv(block) z the coal distance opens at |z| (FD)."""
    task = ObstacleAvoidance()
    single = checked = 0
    while checked < CONFIGURATIONS:
        q = random_positions(workcell, rng)
        clearance = Clearance(workcell, spheres_beside_links(workcell, q, rng))
        state = state_at(workcell, q, clearance)
        rows = rows_now(task, state)
        hits = [h for h in state.nearby.obstacles if h.distance < task.influence]
        if min(h.distance for h in state.nearby.obstacles) < 0.005:
            continue  # a sphere touches another link: distances are not smooth there
        checked += 1
        links = list(dict.fromkeys(h.a for h in hits))
        J, z = rows
        assert J.shape == (3 * len(links), workcell.dof) and z.shape == (3 * len(links),)
        for k, link in enumerate(links):
            link_hits = [h for h in hits if h.a == link]
            nearest = min(link_hits, key=lambda h: h.distance)
            joint = clearance.links[link].joint_id
            block, push = J[3 * k : 3 * k + 3], z[3 * k : 3 * k + 3]
            check_jacobian_finite_diff(
                block, point_on_joint(workcell, joint, nearest.point_a, q), q
            )
            if len(link_hits) > 1 or np.linalg.svd(block, compute_uv=False)[-1] < 1e-2:
                continue  # several pushes summed, or a link too near its base to move freely
            single += 1
            d = nearest.distance
            size = min(task.gain * (1 / d - 1 / task.influence), task.cap)
            np.testing.assert_allclose(push, -size * nearest.normal, rtol=0, atol=1e-12)
            body, obstacle = clearance.links[link], clearance.obstacles[nearest.b]
            rate = fd_rate(
                lambda x, body=body, obstacle=obstacle: coal_distance(workcell, body, obstacle, x),
                q,
                np.linalg.pinv(block) @ push,
                DISTANCE_STEP,
            )
            assert rate == pytest.approx(np.linalg.norm(push), abs=ATOL)
    assert single > 0


@pytest.mark.parametrize("clearance_m", [0.0, 0.03])
def test_arm_clearance_rows_are_the_gradients_of_pair_distances(workcell, rng, clearance_m):
    """ArmClearance: one row per arm pair whose gap d - clearance is within the influence,
    each the FD gradient of that pair's coal distance (recomputed at q +- h e_k); the rate
    opens the gap: min(gain (1/gap - 1/influence), cap) > 0."""
    task = ArmClearance(clearance=clearance_m)
    bare = Clearance(workcell, [])
    for q in close_arm_configurations(workcell, rng, 3, high=0.15 + clearance_m):
        state = state_at(workcell, q, bare, within=max(task.proximity_ranges))
        J, z = rows_now(task, state)
        pairs = [h for h in state.nearby.arms if h.distance - clearance_m < task.influence]
        assert J.shape == (len(pairs), workcell.dof)
        for row, rate, hit in zip(J, z, pairs):
            a, b = bare.links[hit.a], bare.links[hit.b]
            assert (a.arm, b.arm) == (0, 1) and not (a.hand and b.hand)
            gradient = fd_jacobian(
                lambda x, a=a, b=b: [coal_distance(workcell, a, b, x)], q, DISTANCE_STEP
            )[0]
            np.testing.assert_allclose(row, gradient, rtol=0, atol=ATOL)
            gap = hit.distance - clearance_m
            expected = min(task.gain * (1 / gap - 1 / task.influence), task.cap)
            assert rate == pytest.approx(expected, rel=1e-12) and rate > 0


def test_arm_clearance_and_obstacles_ask_nothing_when_nothing_is_near(workcell):
    """Without pairs in range neither clearance task has rows."""
    q = np.array([0.0, -math.pi / 2, 0.0, -math.pi / 2, 0.0, 0.0] * 2)  # both arms upright
    bare = Clearance(workcell, [])
    state = state_at(workcell, q, bare, within=0.15)
    assert not state.nearby.obstacles and not state.nearby.arms
    assert ObstacleAvoidance().rows(state) is None and ArmClearance().rows(state) is None


# --- joint tasks ----------------------------------------------------------------------------


def H(q, lower, upper):
    """Eq. 15's criterion per joint: (u - l)^2 / (4 (u - q)(q - l))."""
    return (upper - lower) ** 2 / (4 * (upper - q) * (q - lower))


def test_joint_limit_avoidance_rates_are_minus_gain_gradient_of_H(workcell, rng):
    """JointLimitAvoidance: z_i = clip(-gain dH_i/dq_i, +-cap) with dH/dq by FD of H, one row
    e_i^T for exactly the joints with |z_i| >= threshold; joints near their limits are drawn
    at 0.05 .. 3 rad from one, so rows, dropped joints and capped rates all occur."""
    task = JointLimitAvoidance()
    lower, upper = workcell.lower, workcell.upper
    seen_capped = seen_uncapped = seen_dropped = 0
    for _ in range(6):
        room = np.exp(rng.uniform(math.log(0.05), math.log(3.0), workcell.dof))
        q = np.where(rng.random(workcell.dof) < 0.5, upper - room, lower + room)
        h = 1e-6
        gradient = (H(q + h, lower, upper) - H(q - h, lower, upper)) / (2 * h)
        expected = np.clip(-task.gain * gradient, -task.cap, task.cap)
        keep = np.abs(expected) >= task.threshold
        assert not np.any(np.isclose(np.abs(expected), task.threshold, rtol=1e-6))
        J, z = rows_now(task, state_at(workcell, q))
        np.testing.assert_array_equal(J, np.eye(workcell.dof)[keep])
        np.testing.assert_allclose(z, expected[keep], rtol=1e-6, atol=1e-12)
        seen_capped += int(np.sum(np.abs(expected) == task.cap))
        seen_uncapped += int(np.sum(keep & (np.abs(expected) < task.cap)))
        seen_dropped += int(np.sum(~keep))
    assert seen_capped and seen_uncapped and seen_dropped


def test_joint_limit_avoidance_pushes_back_at_cap_outside_the_limits(workcell):
    """A joint beyond its upper (lower) limit is asked back at -cap (+cap); at the middle of
    every range H is flat and nothing is asked."""
    task = JointLimitAvoidance()
    q = (workcell.lower + workcell.upper) / 2
    assert task.rows(state_at(workcell, q)) is None
    q[2], q[7] = workcell.upper[2] + 0.1, workcell.lower[7] - 0.1
    J, z = rows_now(task, state_at(workcell, q))
    np.testing.assert_array_equal(J, np.eye(workcell.dof)[[2, 7]])
    np.testing.assert_array_equal(z, [-task.cap, task.cap])


def test_posture_drives_q_back_to_the_reference_and_damping_asks_rest(workcell, rng):
    """Posture: J = I and z = gain (q0 - q), so |q - q0| falls at gain |q - q0| along J^+ z
    (FD); Damping: J = I, z = 0."""
    q0, q = random_positions(workcell, rng), random_positions(workcell, rng)
    J, z = rows_now(Posture(q0, gain=0.7), state_at(workcell, q))
    np.testing.assert_array_equal(J, np.eye(workcell.dof))
    rate = fd_rate(lambda x: np.linalg.norm(x - q0), q, np.linalg.pinv(J) @ z)
    assert rate == pytest.approx(-0.7 * np.linalg.norm(q - q0), rel=1e-8)
    J, z = rows_now(Damping(workcell.dof), state_at(workcell, q))
    np.testing.assert_array_equal(J, np.eye(workcell.dof))
    np.testing.assert_array_equal(z, np.zeros(workcell.dof))
