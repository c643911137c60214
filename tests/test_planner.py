"""The paper's results on two UR5s (section 5), computed from the returned joint positions
by forward kinematics, and each secondary criterion against the same task without it."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from conftest import UR5_DH, dh_description, pose
from planning import example, point_to_segment, positions, relative_poses, run, tool_poses

MM = 1e-3


def waypoint_positions(body: dict) -> list[np.ndarray]:
    return [np.array([w["position"][k] for k in "xyz"]) for w in body["tasks"][0]["waypoints"]]


@pytest.fixture(scope="module")
def square():
    body = example("square_two_ur5")
    return body, run(body)


def test_square_is_a_square_in_tool1_frame(square):
    body, trajectory = square
    assert trajectory.status == "succeeded"
    poses = relative_poses(body, trajectory)
    corners = [poses[0].translation] + waypoint_positions(body)
    edges = list(zip(corners[:-1], corners[1:]))
    for T in poses:
        assert min(point_to_segment(T.translation, a, b) for a, b in edges) <= 1 * MM
    for corner in corners[1:]:
        assert min(np.linalg.norm(T.translation - corner) for T in poses) <= 1 * MM
    # The relative orientation is held while the relative position goes round.
    assert max(np.linalg.norm(pin.log3(poses[0].rotation.T @ T.rotation)) for T in poses) <= 1e-3
    assert trajectory.metrics.max_position_error <= 1 * MM


def test_square_moves_both_arms_and_is_open_in_the_world(square):
    body, trajectory = square
    q = positions(trajectory)
    assert np.abs(q[:, :6] - q[0, :6]).max() > 0.05 and np.abs(q[:, 6:] - q[0, 6:]).max() > 0.05
    tools = tool_poses(body, trajectory)
    world_1 = np.array([t[0].translation for t in tools])
    world_2 = np.array([t[1].translation for t in tools])
    assert np.linalg.norm(world_1 - world_1[0], axis=1).max() > 0.01  # tool 1 itself moves
    # Fig. 5: the world path of tool 2 is not the relative square (it does not close up
    # into the same shape): its extent differs from the square's 0.1 m sides.
    extent = world_2.max(axis=0) - world_2.min(axis=0)
    assert not np.allclose(np.sort(extent)[-2:], [0.1, 0.1], atol=5 * MM)


def test_timestamps_and_velocity_limits(square):
    body, trajectory = square
    t = np.array([p.time_from_start for p in trajectory.points])
    assert np.all(np.diff(t) > 0)
    q = positions(trajectory)
    finite_difference = np.abs(np.diff(q, axis=0)) / np.diff(t)[:, None]
    assert finite_difference.max(axis=0).max() <= 3.2 + 1e-9  # UR5 velocity limits: 3.15 / 3.2 rad/s
    assert np.abs(np.array([p.velocities for p in trajectory.points])).max() <= 3.2
    assert trajectory.points[0].velocities == [0.0] * 12 and trajectory.points[-1].velocities == [0.0] * 12


def test_screw_advances_pitch_times_turns_while_turning():
    body = example("screw_nut_bolt")
    trajectory = run(body)
    assert trajectory.status == "succeeded"
    screw = body["tasks"][1]
    segment = trajectory.segments[1]
    poses = relative_poses(body, trajectory)[segment.start_index : segment.end_index + 1]
    axis = np.array([screw["axis"][k] for k in "xyz"])
    advance = axis @ (poses[-1].translation - poses[0].translation)
    assert advance == pytest.approx(screw["pitch"] * screw["turns"], rel=0.01)
    turned = sum(axis @ pin.log3(b.rotation @ a.rotation.T) for a, b in zip(poses[:-1], poses[1:]))
    assert turned == pytest.approx(2 * math.pi * screw["turns"], rel=0.01)
    # The nut stays on the bolt's axis throughout.
    point = np.array([screw["point"][k] for k in "xyz"])
    off_axis = [np.linalg.norm(np.cross(axis, T.translation - point)) for T in poses]
    assert max(off_axis) <= 1 * MM


def test_approach_then_mate_converges_with_the_arms_apart():
    body = example("reversal_then_mate")
    trajectory = run(body)
    assert trajectory.status == "succeeded"
    assert [s.converged for s in trajectory.segments] == [True, True]
    approach, mate = trajectory.segments
    poses = relative_poses(body, trajectory)
    target = body["tasks"][1]["waypoints"][-1]["position"]
    assert np.linalg.norm(poses[-1].translation - [target[k] for k in "xyz"]) <= 1e-4
    # Eq. 10 drives the separation straight to its target: it never dips below it, so the
    # parts turn round without running into each other.
    distances = np.array([np.linalg.norm(T.translation) for T in poses[approach.start_index : approach.end_index + 1]])
    target_distance = np.linalg.norm([body["tasks"][0]["target"]["position"][k] for k in "xyz"])
    assert distances.min() >= target_distance - 1e-4
    assert np.all(np.diff(distances) <= 1e-6)
    # The reversal really happens: half a turn of relative orientation.
    turn = np.linalg.norm(pin.log3(poses[approach.start_index].rotation.T @ poses[approach.end_index].rotation))
    assert turn == pytest.approx(math.pi, abs=0.01)
    assert trajectory.metrics.min_arm_distance > 0.02


def test_obstacle_beside_the_path_is_kept_farther():
    body = example("square_two_ur5")
    # 8 mm from the left UR5's real upper arm (its mesh) at the closest, without avoidance.
    body["workcell"]["obstacles"] = [{"type": "sphere", "center": {"x": -0.05, "y": 0.36, "z": 0.45}, "radius": 0.05}]
    results = {}
    for avoid in (False, True):
        body["secondary"] = {"obstacle_avoidance": avoid}
        results[avoid] = run(body)
        assert results[avoid].status == "succeeded"
        assert results[avoid].metrics.max_position_error <= 1 * MM
    assert results[True].metrics.min_obstacle_distance > results[False].metrics.min_obstacle_distance + 0.005


def test_joint_near_its_limit_moves_away():
    # The left UR5 in DH (its base turned by pi, as the URDF's), wrist 1 given a lower limit
    # 0.19 rad below its start.
    body = example("square_two_ur5")
    description = dh_description(UR5_DH, "standard")
    for link in description["dh"]["links"]:
        link.update(lower=-2 * math.pi, upper=2 * math.pi)
    description["dh"]["links"][3]["lower"] = -0.2
    body["workcell"]["robots"][0].update(description=description, base=pose(rz=math.pi))
    margins = {}
    for avoid in (False, True):
        body["secondary"] = {"joint_limit_avoidance": avoid}
        trajectory = run(body)
        assert trajectory.status == "succeeded" and trajectory.metrics.max_position_error <= 1 * MM
        margins[avoid] = positions(trajectory)[:, 3] + 0.2
    start = margins[True][0]
    assert margins[True][-1] > start + 0.05  # moved away from the limit
    assert margins[True].min() >= start - 1e-6  # and never towards it
    assert margins[True][-1] > margins[False][-1] + 0.05


def test_pointing_constraint_keeps_a_tool_axis_vertical():
    body = example("square_two_ur5")
    tilts = {}
    for constrained in (False, True):
        body["secondary"] = {"absolute": [{"robot": 2, "type": "pointing", "axis": {"x": 1.0}, "world_axis": {"z": 1.0}}]} if constrained else {}
        trajectory = run(body)
        assert trajectory.status == "succeeded" and trajectory.metrics.max_position_error <= 1 * MM
        axes = [tools[1].rotation[:, 0] for tools in tool_poses(body, trajectory)]
        tilts[constrained] = max(math.degrees(math.acos(min(1.0, a[2]))) for a in axes)
    assert tilts[True] <= 2.0
    assert tilts[False] > 4.0  # without it the square tips the washer


def test_posture_returns_towards_the_start():
    body = example("square_two_ur5")
    drift = {}
    for posture in (False, True):
        body["secondary"] = {"posture": posture}
        trajectory = run(body)
        assert trajectory.status == "succeeded" and trajectory.metrics.max_position_error <= 1 * MM
        q = positions(trajectory)
        drift[posture] = np.linalg.norm(q[-1] - q[0])
    assert drift[True] < 0.5 * drift[False]


def test_unreachable_target_fails_with_a_reason():
    body = example("square_two_ur5")
    body["tasks"] = [{"type": "approach", "target": {"position": {"z": 3.0}}}]
    trajectory = run(body)
    assert trajectory.status == "failed"
    assert trajectory.reason.startswith("task 0 (approach)") and "out of reach" in trajectory.reason
    assert trajectory.segments[0].converged is False and len(trajectory.points) > 1


def test_printed_eq11_form_is_available():
    body = example("square_two_ur5")
    body["secondary"] = {"joint_limit_avoidance": True, "self_motion": "projected"}
    trajectory = run(body)
    assert trajectory.status == "succeeded" and trajectory.metrics.max_position_error <= 1 * MM
