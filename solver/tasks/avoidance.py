"""Keeping clear (section 4): links away from obstacles (eqs. 13-14), the arms apart, each arm's
links apart."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, cast

import numpy as np

from . import Priority, TaskRows

NOT_NEEDED = -math.inf  # a proximity range: this kind of pair is not looked at

if TYPE_CHECKING:
    from ..clearance import Proximity
    from ..step import StepState


@dataclass(frozen=True)
class ObstacleAvoidance:
    """Per link near obstacles, three rows J_iO qdot = z_iO: the point Jacobian of its closest
    point (eq. 13) and the push of eq. 14, summed over the obstacles within the influence
    distance d_i, offset so it starts from zero there and capped per link."""

    gain: float = 0.01  # m^2/s: 1 cm/s away at 1 m, 10 cm/s at 10 cm
    influence: float = 0.25  # m
    cap: float = 0.3  # m/s, the most asked of one link
    name: ClassVar[str] = "obstacle"
    level: ClassVar[Priority] = Priority.CLEARANCE_LIMITS_POSTURE

    @property
    def proximity_ranges(self) -> tuple[float, float, float]:
        """How far (obstacle, arm, self pairs) it looks: what Clearance.nearby measures
        (NOT_NEEDED: that kind not at all)."""
        return (self.influence, NOT_NEEDED, NOT_NEEDED)

    @property
    def kept_clearances(self) -> tuple[float, float, float]:
        """The distance it keeps per kind (obstacle, arm, self; NOT_NEEDED: none)."""
        return (0.0, NOT_NEEDED, NOT_NEEDED)

    def rows(self, state: StepState) -> TaskRows | None:
        """Lewis eq. 14: z_iO = -n_hat / d per link near an obstacle (here gain sum over its
        obstacles of -n_hat (1/d - 1/d_i), m/s), on the point Jacobian of its closest point."""
        by_link: dict[int, list[Proximity]] = {}
        for hit in state.nearby.obstacles:
            if hit.distance < self.influence:
                by_link.setdefault(hit.a, []).append(hit)
        if not by_link:
            return None
        blocks, rates = [], []
        for link, link_hits in by_link.items():
            nearest = min(link_hits, key=lambda h: h.distance)
            pushes = (
                -h.normal * (1.0 / max(h.distance, 1e-6) - 1.0 / self.influence) for h in link_hits
            )
            z: np.ndarray = self.gain * cast(np.ndarray, sum(pushes))
            norm = np.linalg.norm(z)
            rates.append(z * (self.cap / norm) if norm > self.cap else z)
            blocks.append(state.link_point_jacobian(link, nearest.point_a))
        return np.vstack(blocks), np.concatenate(rates)


@dataclass(frozen=True)
class ArmClearance:
    """The arms kept apart: per pair of bodies (one per arm) whose gap g = d - clearance is
    within `influence`, one row n_hat^T (J_b - J_a) qdot = gain (1/g - 1/influence) (the
    rate the gap opens, m/s, at most `cap`), as eq. 14 asks of obstacles. A pair closer
    than the clearance at the start (Proximity.ceiling) keeps its start distance."""

    clearance: float = 0.0  # m
    gain: float = 0.01  # m^2/s
    influence: float = 0.15  # m
    cap: float = 0.3  # m/s
    name: ClassVar[str] = "arms"
    level: ClassVar[Priority] = Priority.CLEARANCE_LIMITS_POSTURE

    @property
    def proximity_ranges(self) -> tuple[float, float, float]:
        return (NOT_NEEDED, self.clearance + self.influence, NOT_NEEDED)

    @property
    def kept_clearances(self) -> tuple[float, float, float]:
        return (NOT_NEEDED, self.clearance, NOT_NEEDED)

    @staticmethod
    def pairs(state: StepState) -> list[Proximity]:
        return state.nearby.arms

    def rows(self, state: StepState) -> TaskRows | None:
        blocks, rates = [], []
        for hit in self.pairs(state):
            gap = hit.distance - min(self.clearance, hit.ceiling)
            if gap >= self.influence:
                continue
            J_a = state.link_point_jacobian(hit.a, hit.point_a)
            J_b = state.link_point_jacobian(hit.b, hit.point_b)
            blocks.append(hit.normal @ (J_b - J_a))
            rates.append(min(self.gain * (1.0 / max(gap, 1e-6) - 1.0 / self.influence), self.cap))
        if not blocks:
            return None
        return np.vstack(blocks), np.array(rates)


@dataclass(frozen=True)
class SelfClearance(ArmClearance):
    """Each arm's own links kept apart: ArmClearance's rows on the self pairs (two bodies of
    one arm, both Jacobians that arm's)."""

    influence: float = 0.05  # m: an arm's links sit closer to each other than to the other arm
    name: ClassVar[str] = "self"

    @property
    def proximity_ranges(self) -> tuple[float, float, float]:
        return (NOT_NEEDED, NOT_NEEDED, self.clearance + self.influence)

    @property
    def kept_clearances(self) -> tuple[float, float, float]:
        return (NOT_NEEDED, NOT_NEEDED, self.clearance)

    @staticmethod
    def pairs(state: StepState) -> list[Proximity]:
        return state.nearby.selves
