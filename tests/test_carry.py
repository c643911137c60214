"""The carry task (both hands hold one object: T_R held, the object's frame along world
waypoints), checked by forward kinematics of the returned samples against the request
alone: T_R against its value at the task's start, the object against a dense sampling of
its commanded world path (straight lines and slerps, built here with pinocchio)."""

from __future__ import annotations

import copy
import math

import numpy as np
import pinocchio as pin
import pytest

import schemas
from planning import example, positions, run
from solver.convert import se3_from_pose, workcell_from_schema
from solver.jacobians import KinematicState
from solver.step import StepState
from solver.tasks.absolute import object_jacobian

CARRY = "carry_box_two_ur5"  # a 36 cm box up, over a sphere and down


def _poses(body: dict, trajectory) -> list[tuple[pin.SE3, pin.SE3]]:
    """(tool 1 in the world, T_R) at every returned sample."""
    workcell = workcell_from_schema(schemas.Workcell.model_validate(body["workcell"]))
    out = []
    for q in positions(trajectory):
        state = KinematicState(workcell, q)
        out.append((state.tool_poses[0].copy(), state.relative_pose.copy()))
    return out


def _dense_path(start: pin.SE3, waypoints: list[pin.SE3], per_leg: int = 2000) -> list[pin.SE3]:
    path = []
    for a, b in zip([start, *waypoints[:-1]], waypoints):
        qa, qb = pin.Quaternion(a.rotation), pin.Quaternion(b.rotation)
        for u in np.linspace(0.0, 1.0, per_leg):
            path.append(pin.SE3(qa.slerp(u, qb).toRotationMatrix(), (1 - u) * a.translation + u * b.translation))
    return path


def _angle(R: np.ndarray) -> float:
    return float(np.linalg.norm(pin.log3(R)))


def _check_carry(body: dict, trajectory, task: int) -> tuple[float, float, float, float]:
    """The carry segment's largest T_R drift (m, rad) and object path deviation (m, rad)."""
    segment = next(s for s in trajectory.segments if s.task == task)
    poses = _poses(body, trajectory)[segment.start_index : segment.end_index + 1]
    spec = body["tasks"][task]
    offset = se3_from_pose(schemas.Pose.model_validate(spec.get("object", {})))
    hold = poses[0][1]
    drift = max(np.linalg.norm(T_R.translation - hold.translation) for _, T_R in poses)
    turn = max(_angle(hold.rotation.T @ T_R.rotation) for _, T_R in poses)
    waypoints = [se3_from_pose(schemas.Pose.model_validate(w)) for w in spec["waypoints"]]
    path = _dense_path(poses[0][0] * offset, waypoints)
    points = np.array([P.translation for P in path])
    worst_position = worst_orientation = 0.0
    for tool, _ in poses:
        carried = tool * offset
        position = np.linalg.norm(points - carried.translation, axis=1)
        near = np.argsort(position)[:50]  # the best fit for both among the nearest points
        orientation = np.array([_angle(path[k].rotation.T @ carried.rotation) for k in near])
        best = int(np.argmin(np.maximum(position[near] / 1e-3, orientation / 2e-3)))
        worst_position = max(worst_position, float(position[near][best]))
        worst_orientation = max(worst_orientation, float(orientation[best]))
    end = tool * offset
    assert np.linalg.norm(end.translation - waypoints[-1].translation) < 1e-3
    return drift, turn, worst_position, worst_orientation


@pytest.mark.parametrize("mode", ["pinv", "hqp"])
def test_a_carry_holds_T_R_and_moves_the_box_along_its_world_path(mode):
    body = {**example(CARRY), "mode": mode}
    trajectory = run(body)
    assert trajectory.status == "succeeded", trajectory.reason
    drift, turn, position, orientation = _check_carry(body, trajectory, 0)
    assert drift <= 0.5e-3 and turn <= 1e-3
    assert position <= 1e-3 and orientation <= 2e-3
    assert trajectory.metrics.min_obstacle_distance > 0.0  # up and over the sphere


def _wrist_at_its_limit_carry(mode: str) -> dict:
    """The box turned 0.8 rad about its axis, which turns the right wrist towards its upper
    limit, 0.3 rad away: the 12 joints have no freedom left to turn it otherwise."""
    body = example(CARRY)
    body.update(mode=mode, secondary={})
    body["workcell"]["obstacles"] = []
    body["start"][11] = 2 * math.pi - 0.3
    workcell = workcell_from_schema(schemas.Workcell.model_validate(body["workcell"]))
    tool = KinematicState(workcell, np.array(body["start"])).tool_poses[0]
    end = tool * pin.SE3(pin.utils.rotate("z", -0.8), np.array([0.0, 0.0, 0.2]))
    q = pin.Quaternion(end.rotation)
    body["tasks"] = [{"type": "carry", "object": {"position": {"z": 0.2}}, "waypoints": [
        {"position": dict(zip("xyz", end.translation.tolist())), "orientation": {"x": q.x, "y": q.y, "z": q.z, "w": q.w}}]}]
    return body


def test_hqp_holds_the_joint_limits_a_pinv_carry_crosses():
    upper = 2 * math.pi  # the UR5's wrist_3
    pinv = run(_wrist_at_its_limit_carry("pinv"))
    assert positions(pinv)[:, 11].max() > upper + 0.1  # pinv has no hard limits: it says so
    assert any("joint limits exceeded" in w for w in pinv.warnings)
    hqp = run(_wrist_at_its_limit_carry("hqp"))
    assert positions(hqp)[:, 11].max() <= upper + 1e-9
    assert hqp.status == "failed"  # the path needs the wrist past its limit: it stops short


def test_approach_then_screw_then_carry_the_assembled_part_away():
    body = example("screw_nut_bolt")  # a move to the thread, then the screw: approach it instead
    body["tasks"][0] = {"type": "approach", "target": body["tasks"][0]["waypoints"][-1]}
    workcell = workcell_from_schema(schemas.Workcell.model_validate(body["workcell"]))
    first = run(body)
    assert first.status == "succeeded"
    tool = KinematicState(workcell, positions(first)[-1]).tool_poses[0]
    up = tool.translation + np.array([0.0, 0.0, 0.15])
    q = pin.Quaternion(tool.rotation)
    carry = {"type": "carry", "waypoints": [{"position": dict(zip("xyz", up.tolist())),
                                            "orientation": {"x": q.x, "y": q.y, "z": q.z, "w": q.w}}]}
    for mode in ("pinv", "hqp"):
        mixed = {**copy.deepcopy(body), "mode": mode}
        mixed["tasks"] = [*mixed["tasks"], carry]
        trajectory = run(mixed)
        assert trajectory.status == "succeeded", trajectory.reason
        assert [s.type for s in trajectory.segments if s.task >= 0] == ["approach", "screw", "carry"]
        drift, turn, position, orientation = _check_carry(mixed, trajectory, 2)
        assert drift <= 0.5e-3 and turn <= 1e-3 and position <= 1e-3 and orientation <= 2e-3


def test_the_object_jacobian_is_the_derivative_of_the_object_pose(rng):
    body = example(CARRY)
    workcell = workcell_from_schema(schemas.Workcell.model_validate(body["workcell"]))
    offset = pin.SE3(pin.utils.rotate("x", 0.3), np.array([0.05, -0.02, 0.2]))
    for _ in range(5):
        q = rng.uniform(-2.0, 2.0, workcell.dof)
        J = object_jacobian(StepState(workcell, q, np.zeros(workcell.dof)), offset.translation)
        h = 1e-6
        for j in range(workcell.dof):
            dq = np.zeros(workcell.dof)
            dq[j] = h
            moved = KinematicState(workcell, q + dq).tool_poses[0] * offset
            back = KinematicState(workcell, q - dq).tool_poses[0] * offset
            linear = (moved.translation - back.translation) / (2 * h)
            angular = pin.log3(moved.rotation @ back.rotation.T) / (2 * h)  # world frame
            np.testing.assert_allclose(J[:, j], np.concatenate([linear, angular]), atol=1e-7)
        assert not J[:, 6:].any()  # tool 1 moves with arm 1's joints alone


def test_a_carry_too_long_is_refused_naming_its_waypoints():
    # The object's world path is measured from where tool 1 starts, before any planning.
    from solver.errors import InvalidInput
    from solver.plan import prepare
    from solver.request_limits import PlanLimits

    body = example(CARRY)
    body["tasks"][0]["waypoints"] = [{"position": {"x": 0.5 + 3.0 * (k % 2), "y": 0.0, "z": 0.5}} for k in range(10)]
    with pytest.raises(InvalidInput) as refused:
        prepare(schemas.PlanRequest.model_validate(body), PlanLimits())
    assert refused.value.loc == ("tasks", 0, "waypoints")
