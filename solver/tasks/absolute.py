"""World-frame constraints on one tool (section 5), on its absolute Jacobian (eq. 16)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np
import pinocchio as pin
from numba import njit

from ..sequence import pose_error
from . import Priority, TaskRows

if TYPE_CHECKING:
    from ..step import StepState


@dataclass(frozen=True)
class AbsolutePose:
    """Six rows: tool `arm` (0 or 1) to a world pose, J_A qdot = gain [p_t - p; log3(R_t R^T)]
    (m/s, rad/s; gain in 1/s)."""

    arm: int
    target: pin.SE3
    gain: float = 10.0
    level: ClassVar[Priority] = Priority.ABSOLUTE

    @property
    def name(self) -> str:
        return f"absolute_pose/{self.arm}"

    def rows(self, state: StepState) -> TaskRows:
        error = pose_error(self.target, state.tool_poses[self.arm])
        return state.absolute_jacobian(self.arm), self.gain * error


@dataclass(frozen=True)
class AbsoluteOrientation:
    """The three angular rows of J_A: w = gain log3(R_t R^T) (rad/s)."""

    arm: int
    target: np.ndarray  # rotation matrix
    gain: float = 10.0
    level: ClassVar[Priority] = Priority.ABSOLUTE

    @property
    def name(self) -> str:
        return f"absolute_orientation/{self.arm}"

    def rows(self, state: StepState) -> TaskRows:
        R = state.tool_poses[self.arm].rotation
        return state.absolute_jacobian(self.arm)[3:], self.gain * pin.log3(self.target @ R.T)


@dataclass(frozen=True)
class Pointing:
    """Two rows keeping the tool axis u = R a parallel to `world_axis` w: b_k^T J_w qdot = z_k
    for an orthonormal pair b_1, b_2 perpendicular to u (a turn about u leaves u alone),
    z_k = gain angle b_k . (u x w) / |u x w| (rad/s)."""

    arm: int
    axis: np.ndarray  # unit, in the tool frame
    world_axis: np.ndarray  # unit
    gain: float = 10.0
    level: ClassVar[Priority] = Priority.ABSOLUTE

    @property
    def name(self) -> str:
        return f"pointing/{self.arm}"

    def rows(self, state: StepState) -> TaskRows:
        return _pointing_rows(
            state.tool_poses[self.arm].rotation,
            self.axis,
            self.world_axis,
            state.absolute_jacobian(self.arm)[3:],
            self.gain,
        )


@njit(cache=True)
def _pointing_rows(R, axis, world_axis, angular_jacobian, gain):
    """Pointing's rows and rates (compiled: a few dozen scalar operations). At exactly
    opposite axes any perpendicular turn works: b_1 is used."""
    u = R @ axis
    k = 0
    for i in range(1, 3):
        if abs(u[i]) < abs(u[k]):
            k = i
    helper = np.zeros(3)
    helper[k] = 1.0
    b1 = np.cross(u, helper)
    b1 /= math.sqrt(b1 @ b1)
    b2 = np.cross(u, b1)
    normal = np.cross(u, world_axis)
    sine = math.sqrt(normal @ normal)
    angle = math.atan2(sine, u @ world_axis)
    if sine > 1e-12:
        omega = normal * (angle / sine)
    elif angle > 1.0:
        omega = b1 * angle
    else:
        omega = np.zeros(3)
    rows = np.empty((2, angular_jacobian.shape[1]))
    rows[0] = b1 @ angular_jacobian
    rows[1] = b2 @ angular_jacobian
    z = np.empty(2)
    z[0], z[1] = gain * (b1 @ omega), gain * (b2 @ omega)
    return rows, z


@dataclass(slots=True)
class ObjectPath:
    """carry's second primary: the held object's frame along its world path, J_O qdot =
    s v_ff + v_fb (world frame, m/s and rad/s), in what J_R leaves free. J_O is eq. 16's
    absolute Jacobian of tool 1 carried to the object's origin (v_O = v_1 + w x r, r the
    object's origin from tool 1's, in the world): the object moves rigidly with tool 1, and
    with tool 2 while T_R holds."""

    offset: np.ndarray  # the object's origin in tool 1's frame (m)
    feedforward: np.ndarray  # (6,): the reference's secant twist over the step
    feedback: np.ndarray  # (6,): the gains times the object's pose error
    tracking: bool = True
    time_scale: float = 1.0  # s in [0, 1], set by hqp under the bounds
    name: ClassVar[str] = "object"
    level: ClassVar[Priority] = Priority.RELATIVE_POSITION

    def rows(self, state: StepState) -> TaskRows:
        return object_jacobian(
            state, self.offset
        ), self.time_scale * self.feedforward + self.feedback


def object_jacobian(state: StepState, offset: np.ndarray) -> np.ndarray:
    """The 6xN world-frame Jacobian of the point `offset` (tool 1's frame) moving with tool 1."""
    J = state.absolute_jacobian(0).copy()
    r = state.tool_poses[0].rotation @ offset
    # v_O = v_1 - [r]x w_1
    J[0] += r[2] * J[4] - r[1] * J[5]
    J[1] += r[0] * J[5] - r[2] * J[3]
    J[2] += r[1] * J[3] - r[0] * J[4]
    return J
