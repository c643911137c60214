"""Two arms as one kinematic system of N = n1 + n2 joints, on one pinocchio model.

The model has two branches off the world: robot 1's joints first (placed at B1), then robot
2's (placed at B2). Each branch ends in an operational frame `<robot>/tool` at the held
part's frame (flange * Tl). Every joint has one coordinate, so q is the plain joint vector.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .chain import Chain, ChainJoint
from .errors import InvalidInput
from .geometry import LinkGeometry


@dataclass(frozen=True)
class Arm:
    name: str
    chain: Chain
    base: pin.SE3  # B: arm base in the world
    tool: pin.SE3  # Tl: held part's frame in the arm's last frame
    link_radius: tuple[float, ...]  # one capsule radius per link
    geometry: tuple[LinkGeometry, ...] = ()  # the URDF's collision model; () = the capsules
    geometry_warning: str | None = None  # why the capsules stand in for a URDF's geometry
    parts: tuple[LinkGeometry, ...] = ()  # the held part's shapes, on the last joint


SHARED = 2  # the arm index of the shared joints' bodies (a torso's)


@dataclass(frozen=True)
class LinkCapsule:
    """Link i of an arm: the segment from joint i's origin to the next joint's (or the
    flange's) origin, both in joint i's frame; a prismatic joint's link starts its travel
    (upper - lower) behind its origin along the axis: the sliding link covers its stroke."""

    arm: int
    link: int
    joint_id: int  # pinocchio joint the link moves with
    a: np.ndarray
    b: np.ndarray
    radius: float


def _joint_model(kind: str, axis: np.ndarray) -> pin.JointModel:
    for k, unit in enumerate(np.eye(3)):
        if np.allclose(axis, unit, atol=1e-12):
            letter = "XYZ"[k]
            return getattr(pin, f"JointModel{'R' if kind == 'revolute' else 'P'}{letter}")()
    if kind == "revolute":
        return pin.JointModelRevoluteUnaligned(axis)
    return pin.JointModelPrismaticUnaligned(axis)


def link_radii(radius: float | Sequence[float], dof: int) -> tuple[float, ...]:
    if isinstance(radius, (int, float)):
        return (float(radius),) * dof
    if len(radius) != dof:
        raise InvalidInput(
            ("link_radius",), f"expected one value or {dof} (one per link), got {len(radius)}"
        )
    return tuple(float(r) for r in radius)


@dataclass
class Workcell:
    """The combined model. Holds one pinocchio Data: a Workcell serves one thread.

    `shared`: joints on the way to both tips (a torso), first in q and named
    shared/<joint>, placed from `shared_base`; the arms' chains then start at the last one's
    frame (their `base` relative to it)."""

    arms: tuple[Arm, Arm]
    shared: tuple[ChainJoint, ...] = ()
    shared_base: pin.SE3 = field(default_factory=pin.SE3.Identity)
    shared_radius: float = 0.05  # the shared links' capsules
    model: pin.Model = field(init=False)
    data: pin.Data = field(init=False)

    def __post_init__(self) -> None:
        if self.arms[0].name == self.arms[1].name:
            raise InvalidInput(
                ("robots", 1, "name"),
                f"both robots are named '{self.arms[0].name}'; names must differ",
            )
        model = pin.Model()
        self.tool_frame_ids: list[int] = []
        self.arm_joint_ids: list[list[int]] = []
        self.shared_joint_ids: list[int] = []
        self.capsules: list[LinkCapsule] = []
        self.joint_kinds: list[str] = []
        root = 0
        for joint in self.shared:
            placement = self.shared_base * joint.placement if root == 0 else joint.placement
            root = model.addJoint(
                root, _joint_model(joint.kind, joint.axis), placement, f"shared/{joint.name}"
            )
            self.shared_joint_ids.append(root)
            self.joint_kinds.append(joint.kind)
        for arm_index, arm in enumerate(self.arms):
            self._add_arm(model, arm_index, arm, root)
        self._shared_capsules()
        self.model = model
        self.data = model.createData()
        joints = [*self.shared, *(j for arm in self.arms for j in arm.chain.joints)]
        self.joint_names = [
            model.names[j]
            for j in [*self.shared_joint_ids, *(j for ids in self.arm_joint_ids for j in ids)]
        ]
        self.lower = np.array([j.lower for j in joints])
        self.upper = np.array([j.upper for j in joints])
        self.velocity_limit = np.array([j.velocity for j in joints])
        self.acceleration_limit = np.array([j.acceleration for j in joints])
        self.jerk_limit = np.array([j.jerk for j in joints])  # inf: none
        s, n1 = len(self.shared), self.arms[0].chain.dof
        self.shared_slice = slice(0, s)
        self.arm_slices = (slice(s, s + n1), slice(s + n1, model.nv))

    def _add_arm(self, model: pin.Model, arm_index: int, arm: Arm, root: int) -> None:
        """Arm `arm_index`'s joints from `root` (the world, or the last shared joint), its
        flange and tool frames, and its link capsules."""
        parent = root
        joint_ids = []
        for k, joint in enumerate(arm.chain.joints):
            placement = arm.base * joint.placement if k == 0 else joint.placement
            parent = model.addJoint(
                parent,
                _joint_model(joint.kind, joint.axis),
                placement,
                f"{arm.name}/{joint.name}",
            )
            joint_ids.append(parent)
            self.joint_kinds.append(joint.kind)
        model.addFrame(
            pin.Frame(f"{arm.name}/flange", parent, arm.chain.tip, pin.FrameType.OP_FRAME)
        )
        tool = model.addFrame(
            pin.Frame(f"{arm.name}/tool", parent, arm.chain.tip * arm.tool, pin.FrameType.OP_FRAME)
        )
        self.tool_frame_ids.append(tool)
        self.arm_joint_ids.append(joint_ids)
        ends = [j.placement.translation for j in arm.chain.joints[1:]] + [arm.chain.tip.translation]
        for link, (joint, joint_id, end) in enumerate(zip(arm.chain.joints, joint_ids, ends)):
            start = np.zeros(3)
            if joint.kind == "prismatic":  # the sliding link reaches back over its travel
                start = -(joint.upper - joint.lower) * joint.axis
            self.capsules.append(
                LinkCapsule(arm_index, link, joint_id, start, end.copy(), arm.link_radius[link])
            )

    def _shared_capsules(self) -> None:
        """The shared links' capsules (arm SHARED), each to the next shared joint's origin,
        the last to the arms' bases."""
        ends = [j.placement.translation for j in self.shared[1:]]
        ends.append((self.arms[0].base.translation + self.arms[1].base.translation) / 2)
        for link, (joint_id, end) in enumerate(zip(self.shared_joint_ids, ends)):
            self.capsules.append(
                LinkCapsule(SHARED, link, joint_id, np.zeros(3), end.copy(), self.shared_radius)
            )

    def chain_joint_ids(self, arm: int) -> list[int]:
        """The joints from the world to arm `arm`'s tip (SHARED: the shared joints alone)."""
        own = [] if arm == SHARED else self.arm_joint_ids[arm]
        return [*self.shared_joint_ids, *own]

    @property
    def dof(self) -> int:
        return self.model.nv

    def home(self) -> np.ndarray:
        """Where a request without start / positions begins: each joint at 0, or at the middle
        of its range where 0 is outside it."""
        inside = (self.lower <= 0.0) & (0.0 <= self.upper)
        return np.where(inside, 0.0, (self.lower + self.upper) / 2)

    def check_positions(
        self, positions: Sequence[float] | None, field: tuple = ("positions",)
    ) -> np.ndarray:
        """The joint vector; None is the home configuration."""
        if positions is None:
            return self.home()
        q = np.asarray(positions, dtype=float)
        if q.shape != (self.dof,):
            raise InvalidInput(
                field,
                f"expected {self.dof} joint positions ({self.joint_names[0]} .. "
                f"{self.joint_names[-1]}), got {q.size}",
            )
        if not np.all(np.isfinite(q)):
            raise InvalidInput(field, "joint positions must be finite numbers")
        return q

    def tool_poses(self, q: np.ndarray) -> tuple[pin.SE3, pin.SE3]:
        """World poses of tool 1 and tool 2 (forward kinematics only: data.oMi is left
        filled for whoever needs the link placements next)."""
        pin.forwardKinematics(self.model, self.data, q)
        return tuple(
            pin.updateFramePlacement(self.model, self.data, f).copy() for f in self.tool_frame_ids
        )
