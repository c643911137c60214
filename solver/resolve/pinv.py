"""The paper's pseudo-inverse null-space chain (eqs. 9-12), reproduced as written."""

from __future__ import annotations

import numpy as np

from ..linalg import damped_pseudo_inverse
from ..stack import ApproachTask, MatingTask, StepStack


def resolve(stack: StepStack) -> np.ndarray:
    """qdot for one step.

    Mating (eq. 9): qdot = J_R^+ [v_R; w_R] + qdot_H.
    Approach (eq. 10): qdot = J_RD^+ [d_dot; w] + P_RD J_RP^+ v_R + qdot_H.
    Self-motion (eq. 11): qdot_H = P_JR J_C^+ z_H.
    Inverses are damped only near a singularity (exact elsewhere): a composite of nearly
    parallel rows would otherwise ask for unbounded self-motion."""
    primary = stack.primary
    relative = damped_pseudo_inverse(primary.J_R)
    if isinstance(primary, MatingTask):
        qdot = relative.pinv @ primary.twist
    else:
        distance = damped_pseudo_inverse(primary.J_RD)
        position = damped_pseudo_inverse(primary.J_RP)
        qdot = distance.pinv @ primary.distance_and_rotation + distance.projector @ (position.pinv @ primary.linear)
    composite = stack.composite()
    if composite is not None:
        J_C, z_H = composite
        qdot = qdot + relative.projector @ (damped_pseudo_inverse(J_C).pinv @ z_H)
    return qdot
