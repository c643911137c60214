"""The compiled step kernels (each beside its concept: limits, tasks, the HQP) against
independent formulations: the braking formula, finite differences of eq. 15's H, the
geometry of the pointing rows, and a direct feasibility check of the time scale."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from solver.limits import velocity_bounds
from solver.resolve._qp_kernels import time_scale
from solver.tasks.absolute import _pointing_rows
from solver.tasks.joints import joint_limit_requests

N = 12


def test_speed_bounds_kernel_against_the_braking_formula(rng):
    h = 0.01
    lower, upper = -rng.uniform(1, 3, N), rng.uniform(1, 3, N)
    velocity, acceleration = rng.uniform(0.5, 3, N), rng.uniform(2, 20, N)
    for _ in range(50):
        q = rng.uniform(lower - 0.01, upper + 0.01)  # a few just outside
        qdot = rng.uniform(-velocity, velocity)
        lo, up, lo_kind, up_kind = velocity_bounds(q, qdot, lower, upper, velocity, acceleration, h)
        for i in range(N):
            room_up, room_down = max(upper[i] - q[i], 0.0), max(q[i] - lower[i], 0.0)
            # Braking speed: the largest v with v h + v^2 / (2 a) <= room (the step, then braking).
            brake_up = max(np.roots([1 / (2 * acceleration[i]), h, -room_up]))
            brake_down = max(np.roots([1 / (2 * acceleration[i]), h, -room_down]))
            expect_up = min(velocity[i], room_up / h, brake_up, qdot[i] + acceleration[i] * h)
            expect_down = -min(velocity[i], room_down / h, brake_down, acceleration[i] * h - qdot[i])
            if expect_down > expect_up:  # braking impossible: held where position allows
                expect_up = expect_down = np.clip(qdot[i], -min(velocity[i], room_down / h), min(velocity[i], room_up / h))
            assert up[i] == pytest.approx(expect_up, abs=1e-9) and lo[i] == pytest.approx(expect_down, abs=1e-9)
            assert up[i] >= lo[i]


def test_joint_limit_rows_are_minus_the_gain_times_the_gradient_of_eq_15(rng):
    from solver.tasks import JointLimitAvoidance

    criterion = JointLimitAvoidance(gain=0.02, threshold=0.0, cap=1e9)
    lower, upper = -rng.uniform(1, 3, N), rng.uniform(1, 3, N)
    q = rng.uniform(lower * 0.95, upper * 0.95)
    state = SimpleNamespace(q=q, workcell=SimpleNamespace(lower=lower, upper=upper))
    J, z = criterion.rows(state)

    def H(x, i):
        return (upper[i] - lower[i]) ** 2 / (4 * (upper[i] - x) * (x - lower[i]))

    eps = 1e-6
    gradient = [(H(q[i] + eps, i) - H(q[i] - eps, i)) / (2 * eps) for i in range(N)]
    np.testing.assert_allclose(z, -0.02 * np.array(gradient), rtol=1e-5, atol=1e-9)
    np.testing.assert_array_equal(J, np.eye(N))


def test_time_scale_kernel_is_the_largest_feasible_scale(rng):
    n, h = N, 0.01
    velocity, acceleration = rng.uniform(0.5, 2, n), rng.uniform(5, 20, n)
    checked = scaled = 0
    for _ in range(20):
        J = rng.normal(size=(6, n))
        feedforward, feedback = rng.normal(size=6) * 2.0, rng.normal(size=6) * 1e-3
        qdot = rng.uniform(-0.01, 0.01, n)
        G, g = rng.normal(size=(2, n)), rng.uniform(0.1, 1.0, 2)
        s = time_scale(J, feedforward, feedback, qdot, velocity, acceleration, h, G, g)
        J_pinv = np.linalg.pinv(J)

        def feasible(scale):
            x = qdot + J_pinv @ (scale * feedforward + feedback - J @ qdot)
            return (np.all(np.abs(x) <= velocity + 1e-9) and np.all(np.abs(x - qdot) <= acceleration * h + 1e-9)
                    and np.all(G @ x <= g + 1e-9))

        if not feasible(0.0):
            continue  # nothing to scale: the feedback alone breaks a bound
        assert feasible(s)
        assert s == 1.0 or not feasible(min(s + 1e-6, 1.0))
        checked += 1
        scaled += s < 1.0
    assert checked >= 10 and scaled >= 5  # the bounds really cut the feed-forward


def test_pointing_rows_turn_the_axis_onto_the_world_axis_at_the_gain_rate(rng):
    from scipy.spatial.transform import Rotation

    gain = 10.0
    for _ in range(20):
        R = Rotation.random(random_state=rng.integers(1 << 30)).as_matrix()
        axis, world_axis = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
        J_w = rng.normal(size=(3, N))
        rows, z = _pointing_rows(R, axis, world_axis, J_w, gain)
        u = R @ axis
        basis = np.linalg.lstsq(J_w.T, rows.T, rcond=None)[0].T  # the b_k with rows = b_k^T J_w
        np.testing.assert_allclose(basis @ basis.T, np.eye(2), atol=1e-9)  # orthonormal...
        np.testing.assert_allclose(basis @ u, 0.0, atol=1e-9)  # ...and perpendicular to u
        # Turning at omega = B^T z closes the angle between u and w at gain x angle.
        omega = basis.T @ z
        angle = math.acos(np.clip(u @ world_axis, -1, 1))
        dt = 1e-6
        turned = Rotation.from_rotvec(omega * dt).as_matrix() @ u
        rate = (math.acos(np.clip(turned @ world_axis, -1, 1)) - angle) / dt
        assert rate == pytest.approx(-gain * angle, rel=1e-4, abs=1e-6)


def test_joint_limit_rows_a_hair_from_a_limit_push_back_at_the_cap():
    lower, upper = np.array([-1e-300, 0.0]), np.array([1.0, 1.0])
    q = np.array([0.0, 1.0 - 1e-170])  # (q - l)^2 (u - q)^2 underflows to zero
    J, z = joint_limit_requests(q, lower, upper, 0.02, 0.01, 0.5)
    assert J.shape == (2, 2) and z.tolist() == [0.5, -0.5]
