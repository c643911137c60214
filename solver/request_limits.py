"""What one plan request may ask for (the service sets them from its settings). Light on
purpose: the server process reads it without importing the solver's kinematics."""

from __future__ import annotations

from dataclasses import dataclass

from .urdf import URDFLimits


@dataclass(frozen=True)
class PlanLimits:
    """What one request may ask for (the service sets them from its settings)."""

    max_steps: int = 60_000
    max_path_length: float = 20.0  # m of relative path per move
    max_step_joints: int = 1_000_000  # integration steps x joints (the planner's work)
    max_points: int = 100_000  # samples of the timed trajectory
    urdf: URDFLimits = URDFLimits()
    # Tests only (TANDEM_TEST_STEP_PAUSE): s slept after each integration step, so a plan
    # lasts at least steps x pause on any machine. Never set from a request.
    step_pause: float = 0.0
