"""The paper's Jacobians against central finite differences of the forward kinematics,
and the U_i chain (eqs. 1-6) against the fast path."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from conftest import (
    KINOVA_URDF,
    PANDA_FLANGE,
    PANDA_MDH,
    PANDA_URDF,
    STANFORD_DH,
    UR5_DH,
    UR5_URDF,
    build,
    dh_description,
    pose,
    random_positions,
    robot,
    two_ur5_workcell_dict,
    urdf_description,
)
from solver.jacobians import (
    KinematicState,
    relative_distance_jacobian,
    relative_jacobian_from_u_chain,
    relative_position_jacobian,
)

STEP = 1e-6
FD_TOLERANCE = 1e-6

# A small arm with a prismatic joint on a skew axis, skew revolute axes, and a finger joint off
# the chain (which must be ignored).
PRISMATIC_URDF = """<robot name="slider">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/><link name="finger"/>
  <joint name="turn" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.3" rpy="0 0 0.4"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" velocity="1.5" effort="1"/></joint>
  <joint name="slide" type="prismatic"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.1 0 0.2" rpy="0.3 -0.2 0.1"/><axis xyz="0 0.6 0.8"/>
    <limit lower="-0.2" upper="0.5" velocity="0.3" effort="1"/></joint>
  <joint name="tilt" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0 0.25 0.05" rpy="0 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="-2" upper="2" velocity="1.5" effort="1"/></joint>
  <joint name="grip" type="prismatic"><parent link="l3"/><child link="finger"/>
    <origin xyz="0 0 0.1"/><axis xyz="1 0 0"/><limit lower="0" upper="0.04" velocity="0.1" effort="1"/></joint>
</robot>"""


def workcells() -> dict[str, dict]:
    return {
        "two_ur5_urdf": two_ur5_workcell_dict(),
        "ur5_dh_beside_ur5_urdf": {"robots": [
            robot("dh", dh_description(UR5_DH, "standard"), pose(rz=math.pi + 0.3), pose(z=0.05)),
            robot("urdf", urdf_description(UR5_URDF, "base_link", "tool0"), pose(x=1.0, rz=math.pi), pose(x=0.02, ry=0.5)),
        ]},
        "panda_urdf_beside_panda_mdh": {"robots": [
            robot("p", urdf_description(PANDA_URDF, "panda_link0", "panda_link8"), pose(y=-0.5), pose(z=0.1)),
            robot("m", dh_description(PANDA_MDH, "modified"), pose(y=0.5, z=0.1, rx=0.1), pose(z=PANDA_FLANGE + 0.1)),
        ]},
        "prismatic_stanford_and_urdf_slider": {"robots": [
            robot("stanford", dh_description(STANFORD_DH, "standard"), pose(z=0.2), pose(z=0.05)),
            robot("slider", {"urdf": {"xml": PRISMATIC_URDF, "base_link": "base", "tip_link": "l3"}},
                  pose(x=0.8, rz=2.0), pose(z=0.1, rx=0.4)),
        ]},
        "continuous_kinova_beside_ur5": {"robots": [
            robot("kinova", urdf_description(KINOVA_URDF, "base", "j2s6s200_end_effector"), pose(x=-0.3), pose(z=0.1)),
            robot("ur5", {"catalog": "ur5"}, pose(x=0.6, rz=math.pi), pose(z=0.1)),
        ]},
    }


@pytest.fixture(params=list(workcells()), scope="module")
def workcell(request):
    return build(workcells()[request.param])


def rotation_rate(R_plus: np.ndarray, R_minus: np.ndarray, step: float) -> np.ndarray:
    """Angular velocity w (in the frame R is expressed in) from dR/dt = [w]x R."""
    return pin.log3(R_plus @ R_minus.T) / (2 * step)


def finite_difference(workcell, q: np.ndarray, quantity) -> np.ndarray:
    """Column i: (quantity(q + h e_i) (-) quantity(q - h e_i)) / 2h for a quantity returning
    (vector, rotation or None)."""
    columns = []
    for i in range(q.size):
        dq = np.zeros_like(q)
        dq[i] = STEP
        (v_plus, R_plus), (v_minus, R_minus) = quantity(q + dq), quantity(q - dq)
        column = (v_plus - v_minus) / (2 * STEP)
        if R_plus is not None:
            column = np.concatenate([column, rotation_rate(R_plus, R_minus, STEP)])
        columns.append(column)
    return np.column_stack(columns)


def relative_pose(workcell, q):
    T1, T2 = workcell.tool_poses(q)
    return T1.actInv(T2)


def test_relative_jacobian_matches_finite_differences(workcell, rng):
    for _ in range(5):
        q = random_positions(workcell, rng)
        J_R = KinematicState(workcell, q).relative_jacobian()
        fd = finite_difference(workcell, q, lambda x: (relative_pose(workcell, x).translation, relative_pose(workcell, x).rotation))
        assert np.abs(J_R - fd).max() <= FD_TOLERANCE


def test_relative_distance_and_position_jacobians_match_finite_differences(workcell, rng):
    for _ in range(5):
        q = random_positions(workcell, rng)
        state = KinematicState(workcell, q)
        J_R = state.relative_jacobian()
        J_RD = relative_distance_jacobian(state.relative_pose, J_R)
        J_RP = relative_position_jacobian(J_R)
        fd_distance = finite_difference(workcell, q, lambda x: (np.array([np.linalg.norm(relative_pose(workcell, x).translation)]), relative_pose(workcell, x).rotation))
        fd_position = finite_difference(workcell, q, lambda x: (relative_pose(workcell, x).translation, None))
        assert J_RD.shape == (4, workcell.dof) and J_RP.shape == (3, workcell.dof)
        assert np.abs(J_RD - fd_distance).max() <= FD_TOLERANCE
        assert np.abs(J_RP - fd_position).max() <= FD_TOLERANCE


def test_absolute_jacobians_match_finite_differences(workcell, rng):
    q = random_positions(workcell, rng)
    state = KinematicState(workcell, q)
    for arm in (0, 1):
        J = state.absolute_jacobian(arm).copy()
        fd = finite_difference(workcell, q, lambda x: (workcell.tool_poses(x)[arm].translation, workcell.tool_poses(x)[arm].rotation))
        assert np.abs(J - fd).max() <= FD_TOLERANCE
        other = workcell.arm_slices[1 - arm]
        assert not J[:, other].any()  # eq. 16: the other robot's columns are zero


def test_point_jacobian_matches_finite_differences(workcell, rng):
    q = random_positions(workcell, rng)
    state = KinematicState(workcell, q)
    model, data = workcell.model, workcell.data
    for arm in (0, 1):
        ids = workcell.arm_joint_ids[arm]
        joint_id = ids[len(ids) // 2]
        local_point = rng.normal(size=3) * 0.1  # a point fixed on that link
        world_point = data.oMi[joint_id].act(local_point)
        J = state.point_jacobian(joint_id, world_point)

        def point(x):
            pin.forwardKinematics(model, data, x)
            return data.oMi[joint_id].act(local_point), None

        fd = finite_difference(workcell, q, point)
        assert np.abs(J - fd).max() <= FD_TOLERANCE
        downstream = [k for k, jid in enumerate(i for ids_ in workcell.arm_joint_ids for i in ids_) if jid > joint_id]
        assert not J[:, downstream].any()  # eq. 13: joints beyond the link do not move it


def test_u_chain_equals_fast_path(workcell, rng):
    for _ in range(10):
        q = random_positions(workcell, rng)
        fast = KinematicState(workcell, q).relative_jacobian()
        paper = relative_jacobian_from_u_chain(workcell, q)
        assert np.abs(fast - paper).max() <= 1e-10
