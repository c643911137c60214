"""pinv's chain (solver.resolve.pinv) on random two-UR5 configurations against numpy: the
primary tasks met exactly, eqs. 9-11 against np.linalg.pinv, the two self-motion forms against
a null-space basis (scipy) and each other, and PinvResolver's whole-step scaling."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest
from scipy.linalg import null_space
from scipy.spatial.transform import Rotation

from conftest import build, random_positions, two_ur5_workcell_dict
from solver.resolve.pinv import PinvResolver, composite, resolve
from solver.step import StepState, Window
from solver.tasks import (
    AbsoluteOrientation,
    AbsolutePose,
    JointLimitAvoidance,
    Posture,
    Priority,
    RelativeDistance,
    RelativePose,
    RelativePosition,
)

EXACT = 1e-9
SINGULAR = 0.05  # below this smallest singular value the solver damps its inverses
CONFIGURATIONS = 5


@pytest.fixture(scope="module")
def workcell():
    return build(two_ur5_workcell_dict())


def pinv(A: np.ndarray) -> np.ndarray:
    return np.linalg.pinv(A, rcond=1e-10)


def smallest_singular_value(A: np.ndarray) -> float:
    """The smallest nonzero singular value of A (numpy's SVD, rank at 1e-10 relative)."""
    s = np.linalg.svd(A, compute_uv=False)
    return float(s[s > 1e-10 * s[0]][-1])


def near_limit_positions(workcell, rng) -> np.ndarray:
    """Random positions with some joints 0.3 .. 1.5 rad from a limit (joint-limit rows)."""
    q = random_positions(workcell, rng)
    near = rng.random(workcell.dof) < 0.4
    room = rng.uniform(0.3, 1.5, workcell.dof)
    return np.where(near, workcell.upper - room, q)


def regular_states(workcell, rng, count=CONFIGURATIONS, also=(), sample=random_positions):
    """States at sampled configurations where J_R, and each matrix `also(state, J_R)`
    gives, are clear of singularity (smallest nonzero singular value twice the damping
    region's)."""
    found = 0
    while found < count:
        q = sample(workcell, rng)
        state = StepState(workcell, q, np.zeros(workcell.dof))
        J_R = state.relative_jacobian().copy()
        matrices = [J_R] + [f(state, J_R) for f in also]
        if all(smallest_singular_value(M) > 2 * SINGULAR for M in matrices):
            found += 1
            yield state, J_R


def null_projector(J: np.ndarray) -> np.ndarray:
    """P = I - J^+ J by numpy."""
    return np.eye(J.shape[1]) - pinv(J) @ J


@dataclass(frozen=True)
class Rows:
    """A stand-in secondary task with fixed rows (J, z)."""

    J: np.ndarray
    z: np.ndarray
    name: str = "stand_in"
    level: Priority = Priority.CLEARANCE_LIMITS_POSTURE

    def rows(self, state):
        return self.J, self.z


def secondary_sets(workcell, state, rng):
    """Secondary task sets: joint limits and posture, an absolute pose of tool 1 with
    posture, and all three."""
    tool = state.tool_poses[0].copy()
    target = pin.SE3(
        pin.exp3(rng.normal(size=3) * 0.3) @ tool.rotation,
        tool.translation + rng.normal(size=3) * 0.1,
    )
    posture = Posture(random_positions(workcell, rng))
    return [
        [JointLimitAvoidance(), posture],
        [AbsolutePose(0, target, gain=2.0), posture],
        [JointLimitAvoidance(), AbsolutePose(0, target, gain=2.0), posture],
    ]


# --- (a) mating ----------------------------------------------------------------------------


def test_mating_meets_the_twist_exactly_and_self_motion_is_in_J_R_null_space(workcell, rng):
    """Eq. 9: J_R qdot equals the commanded twist to 1e-9 with and without secondary tasks
    (joint limits, posture, an absolute pose), in both self-motion forms; without secondary
    tasks qdot = pinv(J_R) twist (numpy); the self-motion qdot_H satisfies J_R qdot_H = 0."""
    for state, J_R in regular_states(workcell, rng, sample=near_limit_positions):
        twist = rng.normal(size=6) * 0.2
        primary = RelativePose(twist, np.zeros(6))
        bare = resolve(state, [primary])
        np.testing.assert_allclose(bare, pinv(J_R) @ twist, rtol=0, atol=EXACT)
        assert JointLimitAvoidance().rows(state) is not None
        for tasks in secondary_sets(workcell, state, rng):
            for form in ("constrained", "projected"):
                qdot = resolve(state, [primary, *tasks], form)
                np.testing.assert_allclose(J_R @ qdot, twist, rtol=0, atol=EXACT)
                self_motion = qdot - bare
                assert np.linalg.norm(self_motion) > 1e-3  # the secondary tasks did ask
                np.testing.assert_allclose(J_R @ self_motion, 0.0, rtol=0, atol=EXACT)


# --- (b) approach --------------------------------------------------------------------------


def _approach_rows(state, J_R):
    p = state.relative_pose.translation
    J_RD = np.vstack([(p / np.linalg.norm(p)) @ J_R[:3], J_R[3:]])
    return J_RD, J_R[:3]


def test_approach_meets_the_distance_rows_exactly_and_follows_eq_10(workcell, rng):
    """Eq. 10: J_RD qdot equals [d_dot; w] to 1e-9 (J_RD built here from p_R and J_R), and
    qdot = pinv(J_RD) r + P_RD pinv(J_RP) v with numpy's pinv; with posture added, J_RD qdot
    still equals r."""
    also = [lambda state, J_R: _approach_rows(state, J_R)[0]]
    for state, J_R in regular_states(workcell, rng, also=also):
        J_RD, J_RP = _approach_rows(state, J_R)
        r, v = rng.normal(size=4) * 0.2, rng.normal(size=3) * 0.2
        tasks = [RelativeDistance(r), RelativePosition(v)]
        qdot = resolve(state, tasks)
        np.testing.assert_allclose(J_RD @ qdot, r, rtol=0, atol=EXACT)
        expected = pinv(J_RD) @ r + null_projector(J_RD) @ pinv(J_RP) @ v
        np.testing.assert_allclose(qdot, expected, rtol=0, atol=EXACT)
        with_posture = resolve(state, [*tasks, Posture(random_positions(workcell, rng))])
        np.testing.assert_allclose(J_RD @ with_posture, r, rtol=0, atol=EXACT)


def test_approach_as_printed_misses_an_attainable_position_rate(workcell, rng):
    """Eq. 10 as printed adds P_RD J_RP^+ v_R, the position rows' own least squares projected
    into J_RD's null space, not the least squares within that null space,
    (J_RP P_RD)^+ (v - J_RP J_RD^+ r) (scipy's null-space basis here). For a v_R that J_R can
    meet together with r, the latter meets it exactly and the printed form does not: pinv
    reproduces the paper (the closed loop still converges: the error feeds back), and hqp
    solves the levels in order. docs/choices.md says so."""
    also = [lambda state, J_R: _approach_rows(state, J_R)[0]]
    for state, J_R in regular_states(workcell, rng, count=3, also=also):
        J_RD, J_RP = _approach_rows(state, J_R)
        p_hat = state.relative_pose.translation / np.linalg.norm(state.relative_pose.translation)
        r = rng.normal(size=4) * 0.2
        v_perp = rng.normal(size=3) * 0.2
        v = p_hat * r[0] + v_perp - p_hat * (p_hat @ v_perp)
        qdot = resolve(state, [RelativeDistance(r), RelativePosition(v)])
        N = null_space(J_RD)
        first = pinv(J_RD) @ r
        best = first + N @ np.linalg.lstsq(J_RP @ N, v - J_RP @ first, rcond=None)[0]
        assert np.linalg.norm(J_RP @ best - v) <= EXACT  # v is attainable
        assert np.linalg.norm(J_RP @ qdot - v) > 1e-3  # the printed form misses it


# --- (c) the self-motion against numpy -----------------------------------------------------


def stacked_rows(state, tasks):
    """J_C and z_H stacked here from each secondary task's rows (all of these are secondary)."""
    rows = [task.rows(state) for task in tasks]
    rows = [r for r in rows if r is not None]
    return np.vstack([J for J, _ in rows]), np.concatenate([z for _, z in rows])


def test_constrained_and_projected_self_motion_equal_their_numpy_formulas(workcell, rng):
    """Away from singularities: `constrained` qdot_H = pinv(J_C P) z_H and `projected`
    qdot_H = P pinv(J_C) z_H, with P = I - pinv(J_R) J_R, all by np.linalg.pinv; the
    constrained form is also the minimum-norm least squares over a null-space basis of J_R
    (scipy.linalg.null_space + lstsq)."""
    checked = 0
    for state, J_R in regular_states(workcell, rng, count=8, sample=near_limit_positions):
        for tasks in secondary_sets(workcell, state, rng):
            J_C, z_H = stacked_rows(state, tasks)
            P = null_projector(J_R)
            if min(smallest_singular_value(J_C @ P), smallest_singular_value(J_C)) < 2 * SINGULAR:
                continue  # the solver damps there: not the exact formulas
            checked += 1
            twist = rng.normal(size=6) * 0.1
            primary = RelativePose(twist, np.zeros(6))
            first = pinv(J_R) @ twist
            constrained = resolve(state, [primary, *tasks], "constrained") - first
            projected = resolve(state, [primary, *tasks], "projected") - first
            np.testing.assert_allclose(constrained, pinv(J_C @ P) @ z_H, rtol=0, atol=EXACT)
            np.testing.assert_allclose(projected, P @ pinv(J_C) @ z_H, rtol=0, atol=EXACT)
            N = null_space(J_R)
            y = np.linalg.lstsq(J_C @ N, z_H, rcond=None)[0]
            np.testing.assert_allclose(constrained, N @ y, rtol=0, atol=1e-8)
    assert checked >= 8


def test_composite_stacks_secondary_rows_in_task_order_and_skips_primaries(workcell, rng):
    """composite(): the secondary tasks' rows stacked in the order given, an ABSOLUTE-level
    one included (its rows against pinocchio's world-frame angular Jacobian, its rates
    against scipy's log), primary tasks and tasks asking nothing left out; None when no
    secondary task asks."""
    q = (workcell.lower + workcell.upper) / 2  # no joint-limit rows at mid-range
    state = StepState(workcell, q, np.zeros(workcell.dof))
    A, a = rng.normal(size=(2, workcell.dof)), rng.normal(size=2)
    B, b = rng.normal(size=(3, workcell.dof)), rng.normal(size=3)
    target = Rotation.random(random_state=rng).as_matrix()
    R = state.tool_poses[1].rotation
    tasks = [
        Rows(A, a),
        RelativePose(np.ones(6), np.zeros(6)),
        JointLimitAvoidance(),
        AbsoluteOrientation(1, target),  # level ABSOLUTE = SECONDARY: in the composite
        RelativePosition(np.ones(3)),
        Rows(B, b),
    ]
    J_C, z_H = composite(state, tasks)
    J_w = pin.getFrameJacobian(
        workcell.model,
        workcell.data,
        workcell.tool_frame_ids[1],
        pin.LOCAL_WORLD_ALIGNED,
    )[3:]
    np.testing.assert_array_equal(J_C, np.vstack([A, J_w, B]))
    orientation = 10.0 * Rotation.from_matrix(target @ R.T).as_rotvec()
    np.testing.assert_allclose(z_H, np.concatenate([a, orientation, b]), rtol=0, atol=1e-12)
    assert composite(state, tasks[1:3]) is None


# --- (d) when the two forms agree ----------------------------------------------------------


def test_self_motion_forms_agree_for_rows_in_the_tangent_plane(workcell, rng):
    """A stand-in secondary task whose rows A P already lie in J_R's null space (P by numpy):
    `constrained` and `projected` give the same qdot (1e-9), and it meets those rows
    exactly (3 rows in a 6-dimensional self-motion)."""
    checked = 0
    for state, J_R in regular_states(workcell, rng, count=8):
        P = null_projector(J_R)
        A = rng.normal(size=(3, workcell.dof)) @ P
        if smallest_singular_value(A) < 2 * SINGULAR:
            continue
        checked += 1
        z = rng.normal(size=3) * 0.1
        tasks = [RelativePose(rng.normal(size=6) * 0.1, np.zeros(6)), Rows(A, z)]
        constrained = resolve(state, tasks, "constrained")
        projected = resolve(state, tasks, "projected")
        np.testing.assert_allclose(constrained, projected, rtol=0, atol=EXACT)
        np.testing.assert_allclose(A @ constrained, z, rtol=0, atol=EXACT)
    assert checked >= 5


def test_constrained_form_keeps_more_of_a_one_arm_criterion(workcell, rng):
    """Posture-like rows on arm 1's joints alone (outside the tangent plane): both forms keep
    J_R qdot exact, the constrained form reaches the least secondary residual
    ||J_C qdot_H - z_H|| there is within J_R's null space (scipy basis), and the projected
    form's is clearly larger."""
    arm = workcell.arm_slices[0]
    J_C = np.eye(workcell.dof)[arm]
    also = [lambda state, J_R: J_C @ null_projector(J_R)]
    for state, J_R in regular_states(workcell, rng, also=also):
        z_H = rng.normal(size=J_C.shape[0]) * 0.2
        twist = rng.normal(size=6) * 0.1
        tasks = [RelativePose(twist, np.zeros(6)), Rows(J_C, z_H)]
        first = pinv(J_R) @ twist
        residual = {}
        for form in ("constrained", "projected"):
            qdot = resolve(state, tasks, form)
            np.testing.assert_allclose(J_R @ qdot, twist, rtol=0, atol=EXACT)
            residual[form] = np.linalg.norm(J_C @ (qdot - first) - z_H)
        N = null_space(J_R)
        best = np.linalg.norm(J_C @ N @ np.linalg.lstsq(J_C @ N, z_H, rcond=None)[0] - z_H)
        assert residual["constrained"] == pytest.approx(best, abs=1e-9)
        assert residual["constrained"] < 0.9 * residual["projected"]


# --- (e) PinvResolver's step scaling -------------------------------------------------------


def test_pinv_resolver_scales_the_whole_step_under_the_velocity_limit(workcell, rng):
    """When resolve's qdot exceeds the velocity limit, the step's joint velocity
    (qdot seconds / step, what the planner integrates) is resolve's qdot times one common
    factor 1 / max|qdot_i| / limit_i: the direction is kept and the largest ratio is exactly
    1; the reference advances as much (time_scale = that factor)."""
    step = 0.01
    for state, _ in regular_states(workcell, rng):
        tasks = [
            RelativePose(rng.normal(size=6), np.zeros(6)),
            AbsoluteOrientation(1, np.eye(3), gain=1.0),
        ]
        raw = resolve(state, tasks)
        limit = np.abs(raw) * rng.uniform(0.3, 3.0, workcell.dof) + 1e-3
        peak = np.max(np.abs(raw) / limit)
        assert peak > 1.0
        result = PinvResolver(limit, step)(state, tasks, [], Window(step, 0.0))
        velocity = result.qdot * (result.seconds / step)
        ratios = velocity / raw
        np.testing.assert_allclose(ratios, ratios[0], rtol=1e-12, atol=0)
        assert ratios[0] == pytest.approx(1.0 / peak, rel=1e-12)
        assert np.max(np.abs(velocity) / limit) == pytest.approx(1.0, abs=1e-12)
        assert result.time_scale == pytest.approx(1.0 / peak, rel=1e-12)
        assert result.progress == result.seconds == pytest.approx(step / peak, rel=1e-12)


def test_pinv_resolver_keeps_a_step_within_the_limit_and_stops_at_the_next_waypoint(workcell, rng):
    """Within the velocity limit the step is the nominal one at time scale 1; a waypoint
    closer than the step shortens it to land there, without changing qdot."""
    step = 0.01
    state, _ = next(regular_states(workcell, rng, count=1))
    tasks = [RelativePose(rng.normal(size=6) * 0.1, np.zeros(6))]
    raw = resolve(state, tasks)
    resolver = PinvResolver(np.abs(raw) * 2 + 1.0, step)
    free = resolver(state, tasks, [], Window(step, 0.3))
    np.testing.assert_array_equal(free.qdot, raw)
    assert (free.seconds, free.progress, free.time_scale) == (step, step, 1.0)
    short = resolver(state, tasks, [], Window(step, 0.3, next_break=0.304))
    np.testing.assert_array_equal(short.qdot, raw)
    assert short.seconds == pytest.approx(0.004, abs=1e-15) and short.time_scale == 1.0
    assert resolver.seconds(Window(step, 0.3, math.inf)) == step
