"""Tasks: what a step asks of the joint velocity, each as rows J qdot = z at a priority level.

One shape for every task, the primary one included (as Pink's tasks): `name`, `level`, and
`rows(state) -> (J, z)` (J: m x N; z: m, in m/s and rad/s), or None when it asks nothing.
The pinv chain resolves the primary levels as eqs. 9-10 write them and every secondary
level as one composite self-motion (eqs. 11-12); hqp solves the levels lexicographically.
"""

from __future__ import annotations

from enum import IntEnum
from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:
    from ..step import StepState


class Priority(IntEnum):
    """Task levels, highest first."""

    RELATIVE = 0  # eq. 9's J_R (mating), or eq. 10's J_RD (approach)
    RELATIVE_POSITION = 1  # eq. 10's J_RP within J_RD's null space; a carried object's path
    ABSOLUTE = 2  # world-frame constraints of one tool (section 5)
    CLEARANCE_LIMITS_POSTURE = 3  # obstacles, the other arm, joint limits, posture (section 4)
    DAMPING = 4  # min ||qdot||^2: hqp's last level, so its optimum is unique


SECONDARY = Priority.ABSOLUTE  # this level and below form the self-motion's composite (eq. 12)

# hqp: level k minimises ||A_k qdot - b_k||^2 + mu_k ||qdot||^2. The primary levels are
# regularised only enough to keep the QP positive definite; the secondary ones are damped
# least squares, so a criterion asking for one joint's velocity cannot drive the rest of
# the self-motion without bound.
LEVEL_DAMPING = {
    Priority.RELATIVE: 1e-6,
    Priority.RELATIVE_POSITION: 1e-6,
    Priority.ABSOLUTE: 0.05,
    Priority.CLEARANCE_LIMITS_POSTURE: 0.05,
    Priority.DAMPING: 0.0,
}

# The name a secondary level is reported under (a primary level takes its task's name).
LEVEL_NAMES = {
    Priority.ABSOLUTE: "absolute",
    Priority.CLEARANCE_LIMITS_POSTURE: "clearance_limits_posture",
    Priority.DAMPING: "damping",
}

TaskRows = tuple[np.ndarray, np.ndarray]


class Task(Protocol):
    @property
    def name(self) -> str: ...

    @property
    def level(self) -> Priority: ...

    def rows(self, state: StepState) -> TaskRows | None: ...


def level_name(level: Priority, task_name: str) -> str:
    """A level's name in reports: a primary task's own, a secondary level's shared one."""
    return task_name if level < SECONDARY else LEVEL_NAMES[level]


from .absolute import AbsoluteOrientation, AbsolutePose, ObjectPath, Pointing  # noqa: E402
from .avoidance import ArmClearance, ObstacleAvoidance, SelfClearance  # noqa: E402
from .joints import Damping, JointLimitAvoidance, Posture  # noqa: E402
from .relative import RelativeDistance, RelativePose, RelativePosition  # noqa: E402

__all__ = [
    "AbsoluteOrientation",
    "AbsolutePose",
    "ArmClearance",
    "Damping",
    "JointLimitAvoidance",
    "LEVEL_DAMPING",
    "ObjectPath",
    "ObstacleAvoidance",
    "Pointing",
    "Posture",
    "Priority",
    "RelativeDistance",
    "RelativePose",
    "RelativePosition",
    "SelfClearance",
    "SECONDARY",
    "Task",
    "TaskRows",
    "level_name",
]
