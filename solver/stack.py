"""The per-step task stack both resolvers read: the relative task of the current phase,
then the secondary rows (section 4)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from .jacobians import relative_position_jacobian
from .tasks import Rows


@dataclass(slots=True)
class MatingTask:
    """Eq. 9's primary: J_R qdot = [v_R; w_R]."""

    J_R: np.ndarray
    twist: np.ndarray  # (6,)


@dataclass(slots=True)
class ApproachTask:
    """Eq. 10's primary: J_RD qdot = [d_dot; w] first, then J_RP qdot = v_R."""

    J_R: np.ndarray
    J_RD: np.ndarray
    distance_and_rotation: np.ndarray  # (4,) [d_dot; w]
    linear: np.ndarray  # (3,) v_R

    @property
    def J_RP(self) -> np.ndarray:
        return relative_position_jacobian(self.J_R)


class Names(Protocol):
    """Names looked up by index (a list, or names made only when asked)."""

    def __getitem__(self, i: int) -> str: ...

    def __len__(self) -> int: ...


@dataclass(slots=True)
class HardConstraints:
    """hqp mode's inequalities for one step: lower <= qdot <= upper and G qdot <= h."""

    lower: np.ndarray  # N
    upper: np.ndarray  # N
    lower_names: Names  # what sets each bound (e.g. "left/elbow_joint position lower")
    upper_names: Names
    G: np.ndarray  # k x N, G x <= h
    h: np.ndarray
    row_names: list[str] = field(default_factory=list)


@dataclass(slots=True)
class StepStack:
    primary: MatingTask | ApproachTask
    secondary: list[Rows] = field(default_factory=list)
    hard: HardConstraints | None = None  # hqp mode's inequalities

    def composite(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Lewis eq. 12: J_C and z_H stacked from every secondary criterion (m/s or rad/s)."""
        if not self.secondary:
            return None
        return np.vstack([r.J for r in self.secondary]), np.concatenate(
            [r.z for r in self.secondary]
        )
