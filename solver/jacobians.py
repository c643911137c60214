"""The paper's Jacobians (section 2) for a two-arm workcell.

Conventions (API.md): T_R = T_tool1^-1 T_tool2; Jacobian rows [v; w]; J_R maps joint rates
to the velocity of tool 2's origin relative to tool 1 and the relative angular velocity,
both expressed in tool 1's frame.

Two constructions of J_R are kept: the fast path from pinocchio's local frame Jacobians
(`KinematicState.relative_jacobian`), used in the planner, and the paper's U_i chain of
eqs. 1-6 (`relative_jacobian_from_u_chain`), kept as the reference.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numba import njit

from .chain import ChainJoint
from .workcell import Workcell

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_LOCAL = pin.ReferenceFrame.LOCAL


def skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for 3-vectors (numpy's cross costs tens of microseconds in the step loop)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


class KinematicState:
    """Everything kinematic at one configuration, from a single pinocchio pass
    (forward kinematics + joint Jacobians). Valid until the workcell's data is reused."""

    def __init__(self, workcell: Workcell, q: np.ndarray):
        self.workcell = workcell
        self.q = q
        model, data = workcell.model, workcell.data
        pin.computeJointJacobians(model, data, q)
        tool_1, tool_2 = workcell.tool_frame_ids
        self.tool_poses = (
            pin.updateFramePlacement(model, data, tool_1),
            pin.updateFramePlacement(model, data, tool_2),
        )
        self.relative_pose = self.tool_poses[0].actInv(self.tool_poses[1])  # T_R

    def absolute_jacobian(self, arm: int) -> np.ndarray:
        """Lewis eq. 16: the 6xN world-frame Jacobian of tool `arm` (0 or 1) at its origin; the
        other arm's columns are zero."""
        wc = self.workcell
        return pin.getFrameJacobian(wc.model, wc.data, wc.tool_frame_ids[arm], _LWA)

    def relative_jacobian(self) -> np.ndarray:
        """J_R (6xN) from the tools' local Jacobians J1, J2 (each in its own tool frame):
        J_R = diag(R_R, R_R) J2 - [I -[p_R]x; 0 I] J1, with (R_R, p_R) = T_R; the arm-2 term
        is eq. 6's rotation of tool 2's twist, the arm-1 term eqs. 4-5's sign flip. Shared
        joints (a torso) move both tools alike: their columns are zero by construction."""
        wc = self.workcell
        model, data = wc.model, wc.data
        T_R = self.relative_pose
        J_R = _relative_jacobian(
            T_R.rotation,
            T_R.translation,
            pin.getFrameJacobian(model, data, wc.tool_frame_ids[0], _LOCAL),
            pin.getFrameJacobian(model, data, wc.tool_frame_ids[1], _LOCAL),
        )
        if wc.shared:
            J_R[:, wc.shared_slice] = 0.0
        return J_R

    def point_jacobian(self, joint_id: int, point: np.ndarray) -> np.ndarray:
        """Lewis eq. 13: the 3xN world linear-velocity Jacobian of a point (world coordinates)
        fixed to the link moved by pinocchio joint `joint_id`; joints beyond it, and the
        other arm's, have zero columns."""
        wc = self.workcell
        J = pin.getJointJacobian(wc.model, wc.data, joint_id, _LWA)
        offset = point - wc.data.oMi[joint_id].translation
        return J[:3] - skew(offset) @ J[3:]


@njit(cache=True)
def _relative_jacobian(R, p, J1, J2):
    """J_R = diag(R, R) J2 - [I -[p]x; 0 I] J1 for T_R = (R, p) and the tools' local
    Jacobians J1, J2 (compiled: one pass over the columns)."""
    n = J1.shape[1]
    J = np.empty((6, n))
    for c in range(n):
        v1, w1 = J1[:3, c], J1[3:, c]
        for i in range(3):
            J[i, c] = R[i, 0] * J2[0, c] + R[i, 1] * J2[1, c] + R[i, 2] * J2[2, c] - v1[i]
            J[3 + i, c] = R[i, 0] * J2[3, c] + R[i, 1] * J2[4, c] + R[i, 2] * J2[5, c] - w1[i]
        # - (-[p]x w1) = p x w1
        J[0, c] += p[1] * w1[2] - p[2] * w1[1]
        J[1, c] += p[2] * w1[0] - p[0] * w1[2]
        J[2, c] += p[0] * w1[1] - p[1] * w1[0]
    return J


def relative_distance_jacobian(relative_pose: pin.SE3, J_R: np.ndarray) -> np.ndarray:
    """Lewis eq. 7: J_RD = [p_hat^T 0; 0 I] J_R (4xN). At zero separation the distance has no
    gradient and its row is zero."""
    p = relative_pose.translation
    distance = np.linalg.norm(p)
    J = np.empty((4, J_R.shape[1]))
    J[0] = (p / distance) @ J_R[:3] if distance > 1e-12 else 0.0
    J[1:] = J_R[3:]
    return J


def relative_position_jacobian(J_R: np.ndarray) -> np.ndarray:
    """Lewis eq. 8: J_RP = [I 0] J_R (3xN)."""
    return J_R[:3]


def _link_transform(joint: ChainJoint, q: float) -> pin.SE3:
    """A_i: the joint's fixed placement followed by its motion."""
    if joint.kind == "revolute":
        motion = pin.SE3(pin.AngleAxis(q, joint.axis).matrix(), np.zeros(3))
    else:
        motion = pin.SE3(np.eye(3), q * joint.axis)
    return joint.placement * motion


def relative_jacobian_from_u_chain(workcell: Workcell, q: np.ndarray) -> np.ndarray:
    """J_R built the paper's way (Lewis eqs. 1-6) from the U_i chain, independent of pinocchio's
    Jacobians. U_i is the transform from joint i's frame to tool 2's frame; a_i is joint i's
    axis and p_i its origin in tool 2's frame. The paper's DH joints turn about z; here the
    axis is the joint's own, which is z for every DH joint."""
    arm1, arm2 = workcell.arms
    s1, s2 = workcell.arm_slices
    columns: list[np.ndarray] = [np.zeros(6)] * workcell.dof  # shared joints: zero (eq. 6)

    def column(U: pin.SE3, joint: ChainJoint, robot1: bool) -> np.ndarray:
        a, p = U.rotation @ joint.axis, U.translation
        sign = -1.0 if robot1 else 1.0
        if joint.kind == "prismatic":
            v, w = sign * a, np.zeros(3)  # eqs. 4-5, prismatic
        else:
            w = sign * a  # eq. 4
            v = cross(w, -p)  # eq. 5
        return np.concatenate([v, w])

    # Eq. 2, robot 2 from its tool back to its base: U = Tl2^-1 A2_n^-1 ...
    U = (arm2.chain.tip * arm2.tool).inverse()
    indices2 = range(s2.start, s2.stop)
    for joint, k in zip(reversed(arm2.chain.joints), reversed(indices2)):
        columns[k] = column(U, joint, robot1=False)
        U = U * _link_transform(joint, q[k]).inverse()
    U = U * arm2.base.inverse() * arm1.base  # U_1 = U_{n1+1} B2^-1 B1 (then A1_1 below)
    for joint, k in zip(arm1.chain.joints, range(s1.start, s1.stop)):
        U = U * _link_transform(joint, q[k])
        columns[k] = column(U, joint, robot1=True)
    inverse_relative_pose = U * arm1.chain.tip * arm1.tool  # eq. 1: T_R^-1
    Rot_R = inverse_relative_pose.rotation.T
    vw = np.column_stack(columns)
    return np.vstack([Rot_R @ vw[:3], Rot_R @ vw[3:]])  # eq. 6
