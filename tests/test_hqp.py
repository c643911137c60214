"""hqp mode: the lexicographic resolver against independent formulations, hard limits that
pinv crosses, the priority order, recovery from a start outside the limits, all backends."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import lsq_linear, minimize

from conftest import UR5_DH, dh_description, pose
from planning import example, positions, run, tool_poses
from solver.limits import Constraints
from solver.resolve.hqp import HierarchicalQP, Objective

BACKENDS = ["proxqp", "osqp", "daqp"]
N = 12


DAMPING = Objective("damping", np.eye(N), np.zeros(N), 0.0)  # min ||x||^2 last: a unique optimum


def random_levels(rng):
    return [Objective("l1", rng.normal(size=(6, N)), rng.normal(size=6)),
            Objective("l2", rng.normal(size=(4, N)), rng.normal(size=4)),
            Objective("l3", rng.normal(size=(5, N)), rng.normal(size=5))]


def box(limit: float) -> Constraints:
    return Constraints.box(-limit * np.ones(N), limit * np.ones(N))


def null_space_hierarchy(levels) -> np.ndarray:
    """Siciliano & Slotine's recursive solution, with numpy's pseudo-inverse."""
    x, P = np.zeros(N), np.eye(N)
    for level in levels:
        M = level.A @ P
        M_pinv = np.linalg.pinv(M, rcond=1e-10)
        x = x + M_pinv @ (level.b - level.A @ x)
        P = P - M_pinv @ M
    return x


@pytest.mark.parametrize("backend", BACKENDS)
def test_three_levels_equal_the_null_space_hierarchy_when_no_bound_binds(backend, rng):
    levels = random_levels(rng)
    solution = HierarchicalQP(backend, shortcut=False).solve(levels + [DAMPING], box(100.0))
    assert np.abs(solution.x - null_space_hierarchy(levels)).max() <= 1e-4
    assert solution.residuals[0][1] <= 1e-5 and solution.residuals[1][1] <= 1e-5  # 6 + 4 rows of 12 fit


@pytest.mark.parametrize("backend", BACKENDS)
def test_three_level_conflict_under_active_bounds_is_lexicographic(backend, rng):
    levels = random_levels(rng)
    hard = box(0.3)
    solution = HierarchicalQP(backend, shortcut=False).solve(levels + [DAMPING], hard)
    x = solution.x
    assert np.all(x <= 0.3 + 1e-12) and np.all(x >= -0.3 - 1e-12) and solution.active
    # Level 1: the best bounded least squares there is (scipy's lsq_linear, independently).
    best_1 = lsq_linear(levels[0].A, levels[0].b, bounds=(-0.3, 0.3), tol=1e-12).cost
    assert 0.5 * np.sum((levels[0].A @ x - levels[0].b) ** 2) <= best_1 + 1e-5
    # Level 2: the best it can do while level 1 keeps its optimum (SLSQP, independently).
    A1x = levels[0].A @ x
    level_2 = minimize(lambda y: 0.5 * np.sum((levels[1].A @ y - levels[1].b) ** 2), x,
                       jac=lambda y: levels[1].A.T @ (levels[1].A @ y - levels[1].b), method="SLSQP",
                       bounds=[(-0.3, 0.3)] * N, constraints=[{"type": "eq", "fun": lambda y: levels[0].A @ y - A1x}],
                       options={"ftol": 1e-12, "maxiter": 500})
    assert 0.5 * np.sum((levels[1].A @ x - levels[1].b) ** 2) <= level_2.fun + 1e-4
    # Every backend lands on the same point.
    reference = HierarchicalQP("daqp", shortcut=False).solve(levels + [DAMPING], hard).x
    assert np.abs(x - reference).max() <= 1e-4


def test_hqp_keeps_the_limits_pinv_crosses_and_still_reaches_the_target():
    # The nut-on-bolt screw with the right wrist started half a turn nearer its upper limit:
    # the pseudo-inverse splits the two turns between the wrists and drives it past 2 pi.
    body = example("screw_nut_bolt")
    body["start"][11] = math.pi / 2
    body["secondary"] = {}
    limit = 2 * math.pi
    results = {}
    for mode in ("pinv", "hqp"):
        body["mode"] = mode
        results[mode] = run(body)
    assert results["pinv"].metrics.max_joint_limit_violation > 1.5  # shown: pinv crosses the limit
    trajectory = results["hqp"]
    assert trajectory.status == "succeeded" and all(s.converged for s in trajectory.segments)
    q = positions(trajectory)
    v = np.array([p.velocities for p in trajectory.points])
    a = np.array([p.accelerations for p in trajectory.points])
    v_limit = np.array([3.15, 3.15, 3.15, 3.2, 3.2, 3.2] * 2)
    assert np.max(np.abs(q) - limit) <= 1e-9 and np.max(np.abs(q[:, 2]) - math.pi) <= 1e-9  # UR5 ranges
    assert np.max(np.abs(v) - v_limit) <= 1e-9
    assert np.max(np.abs(a) - 10.0) <= 1e-9  # the catalog UR5's acceleration limit
    assert trajectory.metrics.max_position_error <= 1e-3 and trajectory.metrics.max_orientation_error <= 1e-3


def test_pinv_and_hqp_track_equally_where_no_inequality_binds():
    body = example("square_two_ur5")
    for mode in ("pinv", "hqp"):
        body["mode"] = mode
        trajectory = run(body)
        assert trajectory.status == "succeeded"
        assert trajectory.metrics.max_position_error <= 1e-3 and trajectory.metrics.max_orientation_error <= 1e-3
        if mode == "hqp":
            active = [c.name for c in trajectory.segments[0].diagnostics.active_constraints if "position" in c.name]
            assert not active  # nothing near a position limit on the square


def test_level_one_is_exact_when_level_two_conflicts():
    # Both tools held still in the world (level 2) against a relative square (level 1).
    body = example("square_two_ur5")
    start = tool_poses(body, run({**body, "tasks": [{"type": "move", "waypoints": [body["tasks"][0]["waypoints"][-1]]}]}))[0]
    absolute = []
    for robot, T in ((1, start[0]), (2, start[1])):
        x, y, z, w = __import__("pinocchio").Quaternion(T.rotation).coeffs()
        absolute.append({"robot": robot, "type": "pose", "target": {
            "position": dict(zip("xyz", T.translation.tolist())), "orientation": {"x": x, "y": y, "z": z, "w": w}}})
    body.update(mode="hqp", secondary={"absolute": absolute})
    trajectory = run(body)
    assert trajectory.status == "succeeded"
    assert trajectory.metrics.max_position_error <= 1e-3  # level 1 exact
    levels = {level.name: level for level in trajectory.segments[0].diagnostics.levels}
    assert levels["relative"].max_residual <= 1e-4
    assert levels["absolute"].max_residual > 1e-3  # level 2 gives way...
    moved = [max(np.linalg.norm(t[k].translation - start[k].translation) for t in tool_poses(body, trajectory)) for k in (0, 1)]
    assert all(0.02 < m < 0.08 for m in moved)  # ...as little as it can: the 0.1 m square is shared


def test_start_outside_limits_is_recovered_first():
    body = example("square_two_ur5")
    description = dh_description(UR5_DH, "standard")
    for link in description["dh"]["links"]:
        link.update(lower=-2 * math.pi, upper=2 * math.pi)
    description["dh"]["links"][3]["lower"] = 0.05  # wrist 1 starts at -0.0091, 0.059 below
    body["workcell"]["robots"][0].update(description=description, base=pose(rz=math.pi))
    body.update(mode="hqp", secondary={})
    trajectory = run(body)
    assert trajectory.status == "succeeded", trajectory.reason
    recovery = trajectory.segments[0]
    assert (recovery.task, recovery.type) == (-1, "recovery")
    q = positions(trajectory)
    assert q[0, 3] < 0.05 and np.all(q[recovery.end_index:, 3] >= 0.05 - 1e-9)
    assert trajectory.metrics.max_position_error <= 1e-3


def test_all_backends_give_the_same_trajectory_with_active_limits():
    body = example("screw_nut_bolt")
    body["start"][11] = math.pi / 2
    body.update(mode="hqp", secondary={})
    runs = {}
    for backend in BACKENDS:
        body["solver"] = backend
        runs[backend] = run(body)
        assert runs[backend].status == "succeeded"
        active = {c.name for s in runs[backend].segments if s.diagnostics for c in s.diagnostics.active_constraints}
        assert "right/wrist_3_joint position upper" in active  # the wrist really sits on its limit
    def task_ends(trajectory) -> np.ndarray:
        """Joint positions where each task ends (at rest; the backends' timings differ a little)."""
        return positions(trajectory)[[segment.end_index for segment in trajectory.segments]]

    reference = task_ends(runs["daqp"])
    for backend in ("proxqp", "osqp"):
        # Solver tolerance 1e-7 rad/s per step, integrated in closed loop over ~1500 steps.
        # The timing follows each path: where the wrist sits on its limit, TOPP-RA's optimum
        # differs by 0.10 s between backends and the smoothed law's local slowdowns by 0.08 s
        # more (measured: 0.18 s of 15.1 s, osqp against daqp).
        assert abs(runs[backend].metrics.duration - runs["daqp"].metrics.duration) <= 0.02 * runs["daqp"].metrics.duration
        assert np.abs(task_ends(runs[backend]) - reference).max() <= 2e-3


def test_velocity_dampers_keep_the_obstacle_distance():
    body = example("square_two_ur5")
    # 8 mm from the left UR5's real upper arm (its mesh) at the closest, without avoidance.
    body["workcell"]["obstacles"] = [{"type": "sphere", "center": {"x": -0.05, "y": 0.36, "z": 0.45}, "radius": 0.05}]
    body.update(mode="hqp", secondary={"obstacle_avoidance": True})
    trajectory = run(body)
    assert trajectory.status == "succeeded" and trajectory.metrics.max_position_error <= 1e-3
    assert trajectory.metrics.min_obstacle_distance >= 0.005 - 1e-6


def test_closed_form_is_the_qp_optimum_when_no_bound_binds_and_steps_aside_when_one_does(rng):
    # Closed form (KKT of each level, level 1 exact) against the QPs, a second formulation.
    damped = [Objective(lv.name, lv.A, lv.b, 0.05 if k else 1e-6) for k, lv in enumerate(random_levels(rng))] + [DAMPING]
    for backend in BACKENDS:
        qp = HierarchicalQP(backend)
        loose = qp.solve(damped, box(100.0))
        assert qp.counts == {"closed form": 1}
        assert np.abs(loose.x - HierarchicalQP(backend, shortcut=False).solve(damped, box(100.0)).x).max() <= 1e-5
        tight = qp.solve(damped, box(0.3))
        assert qp.counts["QPs"] == 1  # the closed form leaves the box: the QPs decide
        assert np.all(np.abs(tight.x) <= 0.3) and tight.active
    # Dependent rows in one level (J_RD and J_RP share the distance direction in eq. 10).
    A = rng.normal(size=(3, N))
    dependent = [Objective("l1", np.vstack([A, A[0] + A[1]]), rng.normal(size=4)), Objective("l2", rng.normal(size=(2, N)), rng.normal(size=2)), DAMPING]
    qp = HierarchicalQP("daqp")
    x = qp.solve(dependent, box(100.0)).x
    assert qp.counts["QPs"] == 1 and np.all(np.isfinite(x))
    best_1 = lsq_linear(dependent[0].A, dependent[0].b, tol=1e-12).cost
    assert 0.5 * np.sum((dependent[0].A @ x - dependent[0].b) ** 2) <= best_1 + 1e-6


def test_the_default_hierarchys_compiled_closed_form_is_the_qps_point_and_the_pseudo_inverses(rng):
    # Eq. 9's primary and damping under joint bounds alone (a request with no secondary
    # criterion): the fused kernel against the QPs on the same hierarchy (shortcut off) and
    # against numpy's pseudo-inverse; where it leaves the bounds, the QPs answer.
    import schemas
    from solver.convert import workcell_from_schema
    from solver.plan import hard_limits, planner_settings
    from solver.resolve.hqp import Hierarchy, HQPResolver, _time_scale
    from solver.step import StepState, Window
    from solver.tasks import Damping, RelativePose

    request = schemas.PlanRequest.model_validate({**example("square_two_ur5"), "mode": "hqp", "secondary": {}})
    workcell = workcell_from_schema(request.workcell)
    settings = planner_settings(request, 1000)
    limits = hard_limits(request, workcell, settings)
    dt = settings.step
    start = np.array(request.start)
    fast = slow = 0
    for trial in range(40):
        q = start + rng.normal(scale=0.2, size=N)
        velocity = rng.normal(scale=0.005, size=N)
        state = StepState(workcell, q, velocity)
        # Every fourth step's feedback (never slowed by the time scale) asks more than the
        # acceleration bounds allow.
        feedforward = rng.normal(scale=0.1, size=6)
        feedback = rng.normal(scale=1.0 if trial % 4 == 0 else 1e-4, size=6)
        resolver = HQPResolver("daqp", dt)
        step = resolver(state, [RelativePose(feedforward, feedback), Damping(N)], limits, Window(dt, 0.0, 1.0))
        hard = Constraints.of([limit.constraint(state, dt) for limit in limits])
        assert np.all(step.qdot <= hard.upper) and np.all(step.qdot >= hard.lower)
        reference = RelativePose(feedforward, feedback)
        reference.time_scale = _time_scale(state, state.relative_jacobian(), feedforward, feedback, hard, dt)
        assert step.time_scale == pytest.approx(reference.time_scale, abs=1e-12)
        qps = HierarchicalQP("daqp", shortcut=False).solve(Hierarchy.of_tasks(state, [reference, Damping(N)]), hard)
        if resolver.qp.counts["closed form"]:
            fast += 1
            J = state.relative_jacobian()
            z = reference.time_scale * feedforward + feedback
            assert np.abs(step.qdot - np.linalg.pinv(J) @ z).max() <= 1e-9 * (1 + np.abs(step.qdot).max())
            assert np.abs(step.qdot - qps.x).max() <= 1e-6
            assert step.report.residuals == [("relative", pytest.approx(np.linalg.norm(J @ step.qdot - z), abs=1e-12))]
        else:  # the closed form left a bound: the general path's QPs decided
            slow += 1
            assert resolver.qp.counts["QPs"] == 1
            assert np.abs(step.qdot - qps.x).max() <= 1e-6
    assert fast >= 10 and slow >= 3, (fast, slow)
