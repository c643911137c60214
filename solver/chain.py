"""One arm as a serial chain of 1-DOF joints, built from DH parameters or from a URDF.

Every arm, whatever its source, becomes the same thing: a list of joints, each with a fixed
placement relative to the previous joint's frame, a unit axis in its own frame, and limits,
then a fixed tip placement. The workcell assembles two of them into one pinocchio model.
Continuous URDF joints become plain angles (one coordinate, unbounded), not pinocchio's
(cos, sin) pairs, so a joint vector is always N plain numbers.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pinocchio as pin

from schemas.bounds import MAX_JOINT_VELOCITY, MIN_JOINT_RANGE, MIN_JOINT_VELOCITY

from .errors import InvalidInput
from .urdf import URDFLimits, chain_urdf

DEFAULT_URDF_ACCELERATION = 10.0  # rad/s^2 or m/s^2: URDF has no acceleration limits


@dataclass(frozen=True)
class ChainJoint:
    name: str
    kind: Literal["revolute", "prismatic"]
    axis: np.ndarray  # unit vector in the joint's own frame
    placement: pin.SE3  # joint frame in the previous joint's frame (the arm base for the first)
    lower: float  # -inf / +inf for a continuous joint
    upper: float
    velocity: float
    acceleration: float
    link: str = ""  # the link the joint moves (its child), as collision reports name it
    jerk: float = math.inf  # rad/s^3 or m/s^3; inf: none published


@dataclass(frozen=True)
class Chain:
    joints: tuple[ChainJoint, ...]
    tip: pin.SE3  # the arm's last frame (flange) in the last joint's frame

    @property
    def dof(self) -> int:
        return len(self.joints)


@dataclass(frozen=True)
class DHRow:
    a: float
    alpha: float
    d: float
    theta_offset: float
    joint_type: Literal["revolute", "prismatic"]
    lower: float
    upper: float
    velocity: float
    acceleration: float


def _rot_x(angle: float) -> pin.SE3:
    return pin.SE3(pin.utils.rotate("x", angle), np.zeros(3))


def _rot_z(angle: float) -> pin.SE3:
    return pin.SE3(pin.utils.rotate("z", angle), np.zeros(3))


def _trans(x: float = 0.0, z: float = 0.0) -> pin.SE3:
    return pin.SE3(np.eye(3), np.array([x, 0.0, z]))


_Z = np.array([0.0, 0.0, 1.0])


def chain_from_dh(rows: Sequence[DHRow], convention: Literal["standard", "modified"]) -> Chain:
    """Standard: A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i); the joint moves about/along z
    before the link's Tx Rx, which is carried into the next joint's placement.
    Modified (Craig): A_i = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i)."""
    joints = []
    carried = pin.SE3.Identity()  # Tx(a) Rx(alpha) of the previous standard-DH link
    for i, row in enumerate(rows):
        # Rz(theta) and Tz(d) commute, so the fixed part can sit before the joint motion.
        fixed = _rot_z(row.theta_offset) * _trans(z=row.d)
        if convention == "standard":
            placement = carried * fixed
            carried = _trans(x=row.a) * _rot_x(row.alpha)
        else:
            placement = _rot_x(row.alpha) * _trans(x=row.a) * fixed
        joints.append(
            ChainJoint(
                name=f"joint{i + 1}",
                kind=row.joint_type,
                axis=_Z.copy(),
                placement=placement,
                lower=row.lower,
                upper=row.upper,
                velocity=row.velocity,
                acceleration=row.acceleration,
                link=f"link{i + 1}",
            )
        )
    tip = carried if convention == "standard" else pin.SE3.Identity()
    return Chain(tuple(joints), tip)


def chain_from_urdf(
    xml: str,
    base_link: str,
    tip_link: str,
    acceleration: float | Sequence[float] | None = None,
    limits: URDFLimits = URDFLimits(),
) -> Chain:
    """The chain from base_link to tip_link; joints off it are ignored (pinocchio only sees the
    chain, after solver.urdf's checks). Errors name the field (xml, base_link, tip_link,
    acceleration) relative to the URDF description."""
    chain_xml = chain_urdf(xml, base_link, tip_link, limits)
    try:
        model = pin.buildModelFromXML(chain_xml)
    except (ValueError, RuntimeError) as error:
        raise InvalidInput(("xml",), f"not a valid URDF model: {error}") from None
    base_frame = model.frames[model.getFrameId(base_link, pin.BODY)]
    tip_frame = model.frames[model.getFrameId(tip_link, pin.BODY)]
    path = _joint_path(model, base_frame, tip_frame, base_link, tip_link)
    accelerations = _accelerations(acceleration, len(path))
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    joints = []
    for k, joint_id in enumerate(path):
        placement = model.jointPlacements[joint_id]
        if k == 0:
            placement = base_frame.placement.actInv(placement)
        joints.append(_chain_joint(model, data, joint_id, placement.copy(), accelerations[k]))
    return Chain(tuple(joints), tip_frame.placement.copy())


def _joint_path(model, base_frame, tip_frame, base_link: str, tip_link: str) -> list[int]:
    """The moving joints from base_link down to tip_link, in order."""
    path = []
    joint_id = tip_frame.parentJoint
    while joint_id != base_frame.parentJoint:
        if joint_id == 0:
            raise InvalidInput(
                ("tip_link",), f"'{tip_link}' is not downstream of base_link '{base_link}'"
            )
        path.append(joint_id)
        joint_id = model.parents[joint_id]
    path.reverse()
    if not path:
        raise InvalidInput(("tip_link",), f"no moving joint between '{base_link}' and '{tip_link}'")
    return path


def _accelerations(acceleration: float | Sequence[float] | None, count: int) -> list[float]:
    """One acceleration limit per chain joint (a URDF has none of its own)."""
    if acceleration is None:
        return [DEFAULT_URDF_ACCELERATION] * count
    if isinstance(acceleration, (int, float)):
        return [float(acceleration)] * count
    if len(acceleration) == count:
        return [float(a) for a in acceleration]
    raise InvalidInput(
        ("acceleration",),
        f"expected 1 or {count} values (one per chain joint), got {len(acceleration)}",
    )


def _chain_joint(model, data, joint_id: int, placement: pin.SE3, acceleration: float) -> ChainJoint:
    """A pinocchio joint (revolute, continuous or prismatic) as a chain joint, its axis from
    the motion subspace at the neutral configuration, its limits checked."""
    joint_model = model.joints[joint_id]
    name = model.names[joint_id]
    if joint_model.nv != 1:
        raise InvalidInput(
            ("xml",),
            f"joint '{name}' ({joint_model.shortname()}) is not revolute, continuous or prismatic",
        )
    motion = np.asarray(data.joints[joint_id].S).ravel()  # [v; w] motion subspace
    linear, angular = motion[:3], motion[3:]
    kind: Literal["revolute", "prismatic"]
    if np.linalg.norm(angular) > 1e-9:
        kind, axis = "revolute", angular / np.linalg.norm(angular)
    else:
        kind, axis = "prismatic", linear / np.linalg.norm(linear)
    continuous = joint_model.nq == 2
    lower = -math.inf if continuous else float(model.lowerPositionLimit[joint_model.idx_q])
    upper = math.inf if continuous else float(model.upperPositionLimit[joint_model.idx_q])
    velocity = float(model.velocityLimit[joint_model.idx_v])
    if not upper - lower >= MIN_JOINT_RANGE:
        raise InvalidInput(
            ("xml",),
            f"joint '{name}' has the position range [{lower:g}, {upper:g}]; "
            f"upper must exceed lower by at least {MIN_JOINT_RANGE:g}",
        )
    if not MIN_JOINT_VELOCITY <= velocity <= MAX_JOINT_VELOCITY:
        raise InvalidInput(
            ("xml",),
            f"joint '{name}' has velocity limit {velocity:g}; it must be within "
            f"[{MIN_JOINT_VELOCITY:g}, {MAX_JOINT_VELOCITY:g}]",
        )
    child = next(
        (f.name for f in model.frames if f.type == pin.BODY and f.parentJoint == joint_id), name
    )
    return ChainJoint(name, kind, axis, placement, lower, upper, velocity, acceleration, child)
