"""Hard limits (hqp mode): inequalities on the joint velocity that every level obeys.

A `Limit` gives, for a step of dt seconds, either bounds lower <= qdot <= upper on each
joint (`JointBounds`: the QP backends take them as simple bounds) or rows G qdot <= h
(`Inequalities`), each with the record of what sets it. `Constraints` holds a step's whole
set; `Constraints.active` names the ones a solution sits on, as `ActiveBound` records.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np
from numba import njit

if TYPE_CHECKING:
    from .step import StepState

# What sets a joint's bound (velocity_bounds' candidates).
VELOCITY, POSITION, BRAKING, ACCELERATION = 0, 1, 2, 3
BOUND_KINDS = ("velocity", "position", "position", "acceleration")  # braking: the position's


@dataclass(frozen=True, slots=True)
class ActiveBound:
    """A hard constraint a step's solution sits on: a joint's bound (`kind` velocity,
    position or acceleration; `side` lower or upper), a distance damper (`kind` distance;
    `source` names the pair), or a level its backend gave up on (`kind` gave_up)."""

    source: str
    kind: str
    side: str = ""

    def __str__(self) -> str:
        if self.kind == "distance":
            return self.source
        if self.kind == "gave_up":
            return f"{self.source} (solver gave up)"
        return f"{self.source} {self.kind} {self.side}"


@dataclass(slots=True)
class JointBounds:
    """lower <= qdot <= upper (rad/s or m/s per joint) and what sets each side (BOUND_KINDS
    indices); `velocity` and `acceleration` are the speed limits alone (the time scale's)."""

    lower: np.ndarray
    upper: np.ndarray
    lower_kind: np.ndarray
    upper_kind: np.ndarray
    joint_names: list[str]
    velocity: np.ndarray
    acceleration: np.ndarray


@dataclass(slots=True)
class Inequalities:
    """G qdot <= h, row k set by sources[k]."""

    G: np.ndarray  # k x N
    h: np.ndarray  # k (m/s)
    sources: list[ActiveBound]


class Limit(Protocol):
    def constraint(self, state: StepState, dt: float) -> JointBounds | Inequalities | None: ...


@dataclass(slots=True)
class Constraints:
    """One step's hard constraints: lower <= qdot <= upper and G qdot <= h."""

    lower: np.ndarray
    upper: np.ndarray
    G: np.ndarray
    h: np.ndarray
    joints: JointBounds | None = None
    row_sources: list[ActiveBound] = field(default_factory=list)

    @classmethod
    def box(cls, lower: np.ndarray, upper: np.ndarray) -> Constraints:
        """Bounds alone (solving levels by hand): joints named q0, q1, ..., each bound a
        velocity bound, no acceleration limit."""
        n = lower.size
        kinds = np.full(n, VELOCITY, np.int8)
        names = [f"q{i}" for i in range(n)]
        speed, no_limit = np.maximum(-lower, upper), np.full(n, np.inf)
        joints = JointBounds(lower, upper, kinds, kinds, names, speed, no_limit)
        return cls(lower, upper, _no_rows(n), _NO_BOUNDS, joints)

    @classmethod
    def of(cls, parts: Sequence[JointBounds | Inequalities | None]) -> Constraints:
        """The step's set from its limits' parts: one JointBounds, any Inequalities."""
        if len(parts) == 1 and isinstance(parts[0], JointBounds):  # the planner's default
            joints = parts[0]
            return cls(joints.lower, joints.upper, _no_rows(joints.lower.size), _NO_BOUNDS, joints)
        joints = next(p for p in parts if isinstance(p, JointBounds))
        rows = [p for p in parts if isinstance(p, Inequalities) and p.h.size]
        if not rows:
            return cls(joints.lower, joints.upper, _no_rows(joints.lower.size), _NO_BOUNDS, joints)
        G = rows[0].G if len(rows) == 1 else np.vstack([r.G for r in rows])
        h = rows[0].h if len(rows) == 1 else np.concatenate([r.h for r in rows])
        sources = [source for r in rows for source in r.sources]
        return cls(joints.lower, joints.upper, G, h, joints, sources)

    def active(
        self, x: np.ndarray, at_upper: np.ndarray, at_lower: np.ndarray, tolerance: float
    ) -> list[ActiveBound]:
        """The constraints x sits on: the joints at their upper and lower bounds (indices),
        then the rows of G x <= h within tolerance (relative to 1 + |h|)."""
        active: list[ActiveBound] = []
        joints = self.joints
        if joints is not None:
            for i in at_upper:
                name, kind = joints.joint_names[i], BOUND_KINDS[joints.upper_kind[i]]
                active.append(ActiveBound(name, kind, "upper"))
            for i in at_lower:
                name, kind = joints.joint_names[i], BOUND_KINDS[joints.lower_kind[i]]
                active.append(ActiveBound(name, kind, "lower"))
        if self.h.size:
            tight = np.flatnonzero(self.h - self.G @ x <= tolerance * (1.0 + np.abs(self.h)))
            active += [self.row_sources[i] for i in tight]
        return active


_NO_ROWS: dict[int, np.ndarray] = {}
_NO_BOUNDS = np.zeros(0)


def _no_rows(n: int) -> np.ndarray:
    rows = _NO_ROWS.get(n)
    if rows is None:
        rows = _NO_ROWS[n] = np.zeros((0, n))
    return rows


def blocked_joints(active: Sequence[ActiveBound]) -> list[str]:
    """The joints held at their position limits (sorted)."""
    return sorted({bound.source for bound in active if bound.kind == "position"})


@dataclass(frozen=True)
class JointSpeedBounds:
    """Joint position limits as velocity bounds over the step (with the braking distance the
    acceleration limit needs), the velocity limits, and the acceleration limits from the
    last step's velocity (`velocity_bounds`)."""

    lower: np.ndarray  # position limits (rad or m)
    upper: np.ndarray
    velocity: np.ndarray  # rad/s or m/s
    acceleration: np.ndarray  # rad/s^2 or m/s^2
    joint_names: list[str]

    def constraint(self, state: StepState, dt: float) -> JointBounds:
        lower, upper, lower_kind, upper_kind = velocity_bounds(
            state.q, state.velocity, self.lower, self.upper, self.velocity, self.acceleration, dt
        )
        return JointBounds(
            lower, upper, lower_kind, upper_kind, self.joint_names, self.velocity, self.acceleration
        )


@njit(cache=True)
def velocity_bounds(q, qdot, lower, upper, velocity, acceleration, h):
    """Per joint, bounds on qdot over a step of h: the velocity limit; the room left to the
    position limits (room / h, and the braking speed a (sqrt(h^2 + 2 room / a) - h) that
    still stops in time); the acceleration limit from the last step's qdot. Where braking
    within the acceleration limit is impossible, position wins. Returns (lower, upper,
    lower_kind, upper_kind), kinds among VELOCITY, POSITION, BRAKING, ACCELERATION."""
    n = q.size
    lo, up = np.empty(n), np.empty(n)
    lo_kind, up_kind = np.empty(n, np.int8), np.empty(n, np.int8)
    for i in range(n):
        v, a = velocity[i], acceleration[i]
        room_up, room_down = max(upper[i] - q[i], 0.0), max(q[i] - lower[i], 0.0)
        candidates_up = (
            v,
            room_up / h,
            a * (math.sqrt(h * h + 2.0 * room_up / a) - h),
            qdot[i] + a * h,
        )
        candidates_down = (
            v,
            room_down / h,
            a * (math.sqrt(h * h + 2.0 * room_down / a) - h),
            a * h - qdot[i],
        )
        best_up, best_down = 0, 0
        for k in range(1, 4):
            if candidates_up[k] < candidates_up[best_up]:
                best_up = k
            if candidates_down[k] < candidates_down[best_down]:
                best_down = k
        up[i], lo[i] = candidates_up[best_up], -candidates_down[best_down]
        up_kind[i], lo_kind[i] = best_up, best_down
        if lo[i] > up[i]:  # cannot brake within the acceleration limit
            safe = min(max(qdot[i], -min(v, room_down / h)), min(v, room_up / h))
            lo[i] = up[i] = safe
            lo_kind[i] = up_kind[i] = POSITION
    return lo, up, lo_kind, up_kind


@dataclass(frozen=True)
class DistanceDampers:
    """Velocity dampers on obstacle, arm and self distances: d_dot >= -xi (d - d_s) / (d_i - d_s)
    for each pair within d_s + d_i, as the row -d_dot <= xi gap / d_i of G qdot <= h."""

    obstacles: bool = False
    arms: bool = False
    arm_safety: float = 0.0  # d_s for the arms: the requested clearance (m)
    obstacle_safety: float = 0.005  # d_s for obstacles (m)
    influence: float = 0.1  # d_i - d_s (m)
    speed: float = 0.2  # xi (m/s)
    selves: bool = False
    self_safety: float = 0.0  # d_s for an arm's own links: the requested clearance (m)
    self_influence: float = 0.05  # d_i - d_s for them (m): they sit closer than other pairs
    body_names: tuple[str, ...] = ()  # Clearance.links' names, for the active bounds

    def _name(self, link: int) -> str:
        return self.body_names[link] if link < len(self.body_names) else f"link {link}"

    @property
    def any(self) -> bool:
        return self.obstacles or self.arms or self.selves

    @property
    def proximity_ranges(self) -> tuple[float, float, float]:
        """How far (obstacle, arm, self pairs) it looks (-inf: not at all)."""
        return (
            self.obstacle_safety + self.influence if self.obstacles else -math.inf,
            self.arm_safety + self.influence if self.arms else -math.inf,
            self.self_safety + self.self_influence if self.selves else -math.inf,
        )

    @property
    def kept_clearances(self) -> tuple[float, float, float]:
        """The distance each kind of pair keeps (obstacle, arm, self; -inf: not kept)."""
        return (
            self.obstacle_safety if self.obstacles else -math.inf,
            self.arm_safety if self.arms else -math.inf,
            self.self_safety if self.selves else -math.inf,
        )

    def constraint(self, state: StepState, dt: float) -> Inequalities | None:
        nearby = state.nearby
        if not (nearby.obstacles or nearby.arms or nearby.selves):
            return None
        rows, bounds, sources = [], [], []
        if self.obstacles:
            for hit in nearby.obstacles:
                gap = hit.distance - self.obstacle_safety
                if gap < self.influence:  # d_dot = -n^T J_a qdot >= -xi gap / d_i
                    rows.append(hit.normal @ state.link_point_jacobian(hit.a, hit.point_a))
                    bounds.append(self.speed * gap / self.influence)
                    name = f"{self._name(hit.a)} – obstacle {hit.b}"
                    sources.append(ActiveBound(name, "distance"))
        for on, safety, influence, hits in (
            (self.arms, self.arm_safety, self.influence, nearby.arms),
            (self.selves, self.self_safety, self.self_influence, nearby.selves),
        ):
            if not on:
                continue
            for hit in hits:
                gap = hit.distance - min(safety, hit.ceiling)
                if gap < influence:
                    J_a = state.link_point_jacobian(hit.a, hit.point_a)
                    J_b = state.link_point_jacobian(hit.b, hit.point_b)
                    rows.append(-hit.normal @ (J_b - J_a))
                    bounds.append(self.speed * gap / influence)
                    name = f"{self._name(hit.a)} – {self._name(hit.b)}"
                    sources.append(ActiveBound(name, "distance"))
        if not rows:
            return None
        return Inequalities(np.vstack(rows), np.array(bounds), sources)
