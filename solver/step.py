"""One integration step as a composition, the way Pink's `solve_ik` composes tasks and limits:

    state = StepState(workcell, q, velocity, nearby)   # one FK pass; J_R and distances on demand
    tasks = [RelativePose(...), JointLimitAvoidance(), Posture(q0), ...]
    limits = [JointSpeedBounds(...), DistanceDampers(...)]   # hqp only
    step = resolver(state, tasks, limits, window)           # the pinv chain or the HQP

The resolver owns its stepping policy and says how far q and the reference advance.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from .clearance import Nearby
from .jacobians import KinematicState
from .workcell import Workcell

if TYPE_CHECKING:
    from .limits import Limit
    from .tasks import Task


NOTHING_NEARBY = Nearby([], [], [])  # the pairs within the planner's proximity range


class StepState(KinematicState):
    """The kinematics of one step: FK and joint Jacobians at q (KinematicState), the last
    step's joint velocity (rad/s or m/s), J_R once, and the pairs nearby when first asked.
    Point Jacobians of a pair's closest points are computed once, whoever asks."""

    def __init__(
        self,
        workcell: Workcell,
        q: np.ndarray,
        velocity: np.ndarray,
        nearby: Callable[[], Nearby] | None = None,
        link_joint_ids: Sequence[int] = (),
    ):
        super().__init__(workcell, q)
        self.velocity = velocity
        self.link_joint_ids = link_joint_ids
        self._find_nearby = nearby
        self._nearby: Nearby | None = None
        self._relative_jacobian: np.ndarray | None = None
        self._point_jacobians: dict[tuple[int, int], np.ndarray] | None = None

    @property
    def nearby(self) -> Nearby:
        if self._nearby is None:
            self._nearby = self._find_nearby() if self._find_nearby else NOTHING_NEARBY
        return self._nearby

    def relative_jacobian(self) -> np.ndarray:
        if self._relative_jacobian is None:
            self._relative_jacobian = super().relative_jacobian()
        return self._relative_jacobian

    def link_point_jacobian(self, link: int, point: np.ndarray) -> np.ndarray:
        """The 3xN Jacobian of a closest point (world coordinates) on clearance link `link`,
        cached for the step by the link and the point's identity (a pair's points live for the
        step; the task and the limit that both ask pass the same arrays)."""
        if self._point_jacobians is None:
            self._point_jacobians = {}
        key = (link, id(point))
        J = self._point_jacobians.get(key)
        if J is None:
            J = self._point_jacobians[key] = self.point_jacobian(self.link_joint_ids[link], point)
        return J


class Window:
    """Where the step starts on its reference: the nominal integration step (s), the reference
    time tau (s), and the next waypoint's time (inf once the reference has ended, or for an
    approach, which has none); `tracking`: a reference is still under way (its time may be
    slowed); `to_break`: the reference time left to the next waypoint (s)."""

    __slots__ = ("step", "tau", "next_break", "tracking", "to_break")

    def __init__(self, step: float, tau: float, next_break: float = math.inf):
        self.step, self.tau, self.next_break = step, tau, next_break
        self.tracking = next_break != math.inf
        self.to_break = next_break - tau


@dataclass(slots=True)
class Step:
    """A resolver's answer: q advances by seconds * qdot, the reference time by `progress`
    (s); `time_scale` is how fast the reference was let run (1: at its own speed)."""

    qdot: np.ndarray
    seconds: float
    progress: float
    time_scale: float
    report: Any = None  # hqp's Solution (per-level residuals, active bounds); None for pinv


class Resolver(Protocol):
    reports: bool  # gives per-level residuals and active bounds (hqp)

    def seconds(self, window: Window) -> float:
        """The integration step it takes from this window (the feed-forward's secant)."""
        ...

    def __call__(
        self, state: StepState, tasks: Sequence[Task], limits: Sequence[Limit], window: Window
    ) -> Step: ...
