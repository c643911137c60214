"""The paper's pseudo-inverse null-space chain (eqs. 9-12), reproduced as written, and its
stepping policy: the whole step scaled under the velocity limits."""

from __future__ import annotations

from collections.abc import Sequence
from typing import cast

import numpy as np
from numba import njit

from ..linalg import damped_pseudo_inverse
from ..step import Step, StepState, Window
from ..tasks import SECONDARY, ObjectPath, Task, TaskRows


def composite(state: StepState, tasks: Sequence[Task]) -> tuple[np.ndarray, np.ndarray] | None:
    """Lewis eq. 12: J_C and z_H stacked from every secondary criterion's rows (m/s, rad/s);
    None when none asks for anything."""
    blocks, rates = [], []
    for task in tasks:
        if task.level >= SECONDARY:
            rows = task.rows(state)
            if rows is not None:
                blocks.append(rows[0])
                rates.append(rows[1])
    if not blocks:
        return None
    return np.vstack(blocks), np.concatenate(rates)


def resolve(
    state: StepState, tasks: Sequence[Task], self_motion: str = "constrained"
) -> np.ndarray:
    """qdot for one step (rad/s or m/s per joint): Lewis eqs. 9-11.

    Mating (eq. 9): qdot = J_R^+ [v_R; w_R] + qdot_H.
    Approach (eq. 10): qdot = J_RD^+ [d_dot; w] + P_RD J_RP^+ v_R + qdot_H.
    Self-motion, section 4: "a least squares solution to a scaled combination of all the
    secondary criteria constrained to lie on the tangent plane of the self-motion
    manifold": qdot_H = (J_C P_JR)^+ z_H (`constrained`, the default), or eq. 11 as
    printed, qdot_H = P_JR J_C^+ z_H (`projected`). They agree when J_C's rows lie in the
    tangent plane; the printed form loses most of a criterion that moves one arm alone.
    Inverses are damped only near a singularity (exact elsewhere): a composite of nearly
    parallel rows would otherwise ask for unbounded self-motion."""
    J_R = state.relative_jacobian()
    stacked = composite(state, tasks)
    if any(isinstance(task, ObjectPath) for task in tasks):
        return _carry(state, tasks, J_R, stacked)
    constrained = stacked is not None and self_motion != "projected"
    # The primary tasks always ask (their rows are J_R's, J_RD's, J_RP's).
    primary = [cast(TaskRows, task.rows(state)) for task in tasks if task.level < SECONDARY]
    J_first, z_first = primary[0]  # J_R itself (mating), or J_RD (approach)
    relative = (  # J_R's inverse: the mating primary's, and the self-motion's projector
        damped_pseudo_inverse(J_R, null_space=constrained)
        if J_first is J_R or stacked is not None
        else None
    )
    first = damped_pseudo_inverse(J_first) if relative is None or J_first is not J_R else relative
    qdot = first.pinv @ z_first
    if len(primary) > 1:  # approach: J_RP within J_RD's null space
        J_position, linear = primary[1]
        qdot = qdot + first.project(damped_pseudo_inverse(J_position).pinv @ linear)
    if stacked is not None:
        assert relative is not None
        J_C, z_H = stacked
        if self_motion == "projected":
            qdot = qdot + relative.project(damped_pseudo_inverse(J_C).pinv @ z_H)
        else:  # (J_C P_JR)^+ = N (J_C N)^+ with P_JR = N N^T: the same singular values
            N = relative.null_space
            qdot = qdot + N @ (damped_pseudo_inverse(J_C @ N).pinv @ z_H)
    return qdot


def _carry(state: StepState, tasks: Sequence[Task], J_R: np.ndarray, stacked) -> np.ndarray:
    """A carry: T_R held (eq. 9, z_R the hold's feedback), the object's path within J_R's
    null space N as the self-motion's first criterion (section 4's constrained form,
    qdot += N (J_O N)^+ (z_O - J_O qdot)), and the secondary criteria's composite as in
    `resolve` within what both leave free."""
    (J_first, z_first), (J_object, z_object) = (
        cast(TaskRows, task.rows(state)) for task in tasks if task.level < SECONDARY
    )
    relative = damped_pseudo_inverse(J_R, null_space=True)
    qdot = relative.pinv @ z_first
    N = relative.null_space
    # Damped only nearer a singularity than J_R is: two arms holding one object often pass
    # within 0.05 of one (s_min of J_O N ~0.03 m on the carry example), and damping there
    # lets the object lag its path by a milliradian.
    carried = damped_pseudo_inverse(
        J_object @ N, max_damping=0.01, singular_region=0.01, null_space=stacked is not None
    )
    qdot = qdot + N @ (carried.pinv @ (z_object - J_object @ qdot))
    if stacked is not None:
        free = N @ carried.null_space
        J_C, z_H = stacked
        qdot = qdot + free @ (damped_pseudo_inverse(J_C @ free).pinv @ z_H)
    return qdot


class PinvResolver:
    """pinv's stepping policy: each step lands on the next waypoint rather than cutting past
    it, and the whole step is scaled so no joint exceeds its velocity limit (never clamping
    one joint, so the relative motion keeps its shape); the reference advances as much."""

    reports = False

    def __init__(self, velocity_limit: np.ndarray, step: float, self_motion: str = "constrained"):
        self.velocity_limit, self.step, self.self_motion = velocity_limit, step, self_motion

    def seconds(self, window: Window) -> float:
        return min(self.step, window.to_break)

    def __call__(self, state: StepState, tasks: Sequence[Task], limits, window: Window) -> Step:
        qdot = resolve(state, tasks, self.self_motion)
        peak = _peak_ratio(qdot, self.velocity_limit)
        time_scale = 1.0 / peak if peak > 1.0 else 1.0
        seconds = min(time_scale * self.step, self.seconds(window))
        return Step(qdot, seconds, seconds, time_scale)


@njit(cache=True)
def _peak_ratio(qdot, limit):
    """max_j |qdot_j| / limit_j."""
    peak = 0.0
    for j in range(qdot.size):
        peak = max(peak, abs(qdot[j]) / limit[j])
    return peak
