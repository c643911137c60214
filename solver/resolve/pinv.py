"""The paper's pseudo-inverse null-space chain (eqs. 9-12), reproduced as written."""

from __future__ import annotations

import numpy as np

from ..linalg import damped_pseudo_inverse
from ..stack import MatingTask, StepStack


def resolve(stack: StepStack, self_motion: str = "constrained") -> tuple[np.ndarray, None]:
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
    primary = stack.primary
    relative = damped_pseudo_inverse(primary.J_R)
    if isinstance(primary, MatingTask):
        qdot = relative.pinv @ primary.twist
    else:
        distance = damped_pseudo_inverse(primary.J_RD)
        position = damped_pseudo_inverse(primary.J_RP)
        qdot = distance.pinv @ primary.distance_and_rotation + distance.projector @ (
            position.pinv @ primary.linear
        )
    composite = stack.composite()
    if composite is not None:
        J_C, z_H = composite
        if self_motion == "projected":
            qdot = qdot + relative.projector @ (damped_pseudo_inverse(J_C).pinv @ z_H)
        else:
            qdot = qdot + damped_pseudo_inverse(J_C @ relative.projector).pinv @ z_H
    return qdot, None
