"""Tasks on the joints themselves: joint-limit avoidance (eq. 15), posture, and damping."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, ClassVar

import numpy as np
from numba import njit

from . import Priority, TaskRows

if TYPE_CHECKING:
    from ..step import StepState


@dataclass(frozen=True)
class JointLimitAvoidance:
    """One row e_i^T qdot = z_i per bounded joint whose beneficial velocity matters
    (`joint_limit_requests`, eq. 15)."""

    gain: float = 0.02  # rad^2/s (the gradient of H is in 1/rad)
    threshold: float = 0.01  # rad/s
    cap: float = 0.3  # rad/s
    name: ClassVar[str] = "joint_limits"
    level: ClassVar[Priority] = Priority.CLEARANCE_LIMITS_POSTURE

    def rows(self, state: StepState) -> TaskRows | None:
        wc = state.workcell
        J, z = joint_limit_requests(
            state.q, wc.lower, wc.upper, self.gain, self.threshold, self.cap
        )
        return (J, z) if z.size else None


@njit(cache=True)
def joint_limit_requests(q, lower, upper, gain, threshold, cap):
    """Lewis eq. 15 per bounded joint: z_i = -gain dH/dq_i (rad/s) with
    H_i = (u - l)^2 / (4 (u - q)(q - l)), which grows without bound at the limits (Zghal,
    Dubey & Euler 1990), capped at `cap`, and `cap` back inwards outside the limits. Returns
    the joints whose |z_i| >= threshold (the paper's dropping rule) as rows e_i^T, and z."""
    n = q.size
    indices, z = np.empty(n, np.int64), np.empty(n)
    count = 0
    for i in range(n):
        lo, hi, x = lower[i], upper[i], q[i]
        if not (math.isfinite(lo) and math.isfinite(hi)):
            continue
        if x >= hi:
            value = -cap
        elif x <= lo:
            value = cap
        else:
            to_upper, to_lower = hi - x, x - lo
            denominator = 4.0 * to_upper * to_upper * to_lower * to_lower
            if denominator > 0.0:
                gradient = (hi - lo) ** 2 * (to_lower - to_upper) / denominator
                value = min(max(-gain * gradient, -cap), cap)
            else:  # within ~1e-80 of a limit (the product underflows): pushed back as at it
                value = cap if to_lower < to_upper else -cap
        if abs(value) >= threshold:
            indices[count], z[count] = i, value
            count += 1
    J = np.zeros((count, n))
    for r in range(count):
        J[r, indices[r]] = 1.0
    return J, z[:count]


@dataclass(frozen=True)
class Posture:
    """Closed paths (section 5): every joint back towards the start, qdot = gain (q_0 - q)
    (gain in 1/s)."""

    reference: np.ndarray
    gain: float = 0.5
    name: ClassVar[str] = "posture"
    level: ClassVar[Priority] = Priority.CLEARANCE_LIMITS_POSTURE

    @cached_property
    def _identity(self) -> np.ndarray:
        return np.eye(self.reference.size)

    def rows(self, state: StepState) -> TaskRows:
        return self._identity, self.gain * (self.reference - state.q)


@dataclass(frozen=True)
class Damping:
    """qdot = 0 at the lowest level: hqp's min ||qdot||^2 over the freedom every task above
    leaves, so the optimum is unique and every backend lands on the same point."""

    dof: int
    name: ClassVar[str] = "damping"
    level: ClassVar[Priority] = Priority.DAMPING

    @cached_property
    def _rows(self) -> TaskRows:
        return np.eye(self.dof), np.zeros(self.dof)

    def rows(self, state: StepState) -> TaskRows:
        return self._rows
