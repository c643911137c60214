"""The primary tasks: the relative motion of tool 2 in tool 1's frame (section 3)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from ..jacobians import relative_distance_jacobian, relative_position_jacobian
from . import Priority, TaskRows

if TYPE_CHECKING:
    from ..step import StepState


@dataclass(slots=True)
class RelativePose:
    """The mating phase's primary (eq. 9): J_R qdot = s v_ff + v_fb, in tool 1's frame (m/s,
    rad/s). v_ff is the reference's feed-forward twist over the step, v_fb the feedback on
    the pose error; the time scale s in [0, 1] slows the reference (hqp sets it under the
    bounds while the reference runs, `tracking`)."""

    feedforward: np.ndarray  # (6,)
    feedback: np.ndarray  # (6,)
    tracking: bool = True
    time_scale: float = 1.0
    name: ClassVar[str] = "relative"
    level: ClassVar[Priority] = Priority.RELATIVE

    def rows(self, state: StepState) -> TaskRows:
        return state.relative_jacobian(), self.time_scale * self.feedforward + self.feedback


@dataclass(slots=True)
class RelativeDistance:
    """The approach phase's first primary (eq. 10): J_RD qdot = [d_dot; w], the separation's
    rate (m/s) and the relative angular velocity (rad/s)."""

    rates: np.ndarray  # (4,)
    name: ClassVar[str] = "relative_distance"
    level: ClassVar[Priority] = Priority.RELATIVE

    def rows(self, state: StepState) -> TaskRows:
        return relative_distance_jacobian(
            state.relative_pose, state.relative_jacobian()
        ), self.rates


@dataclass(slots=True)
class RelativePosition:
    """The approach phase's second primary (eq. 10): J_RP qdot = v_R (m/s), within what the
    distance and rotation leave free."""

    linear: np.ndarray  # (3,)
    name: ClassVar[str] = "relative_position"
    level: ClassVar[Priority] = Priority.RELATIVE_POSITION

    def rows(self, state: StepState) -> TaskRows:
        return relative_position_jacobian(state.relative_jacobian()), self.linear
