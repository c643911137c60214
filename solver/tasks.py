"""Secondary criteria of section 4: each yields rows (J_i, z_i) of the composite
J_C qdot = z_H (eqs. 11-12), or nothing when it has nothing to ask for."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import cast

import numpy as np
import pinocchio as pin

from . import kernels
from .clearance import Proximity
from .jacobians import KinematicState


@dataclass(slots=True)
class Rows:
    name: str
    J: np.ndarray  # m x N
    z: np.ndarray  # m


@dataclass(frozen=True)
class ObstacleAvoidance:
    """Per link near obstacles (eqs. 13-14), the point Jacobian J_iO at its closest point and
    z_iO = gain * sum(-n_hat (1/d - 1/d_i)), the vector sum over the obstacles within the
    influence distance d_i (eq. 14's 1/d, offset so the push starts from zero at d_i)."""

    gain: float = 0.01  # m^2/s: 1 cm/s away at 1 m, 10 cm/s at 10 cm
    influence: float = 0.25  # m
    cap: float = 0.3  # m/s, the most asked of one link

    def rows(
        self, state: KinematicState, link_joint_ids: list[int], hits: list[Proximity]
    ) -> list[Rows]:
        """Lewis eq. 14: z_iO = -n_hat / d per link near an obstacle (scaled and offset as
        above, m/s), on the point Jacobian of its closest point."""
        by_link: dict[int, list[Proximity]] = {}
        for hit in hits:
            if hit.distance < self.influence:
                by_link.setdefault(hit.a, []).append(hit)
        out = []
        for link, link_hits in by_link.items():
            nearest = min(link_hits, key=lambda h: h.distance)
            # Eq. 14's -n/d, less its value at the influence distance so it fades in smoothly.
            pushes = (
                -h.normal * (1.0 / max(h.distance, 1e-6) - 1.0 / self.influence) for h in link_hits
            )
            z: np.ndarray = self.gain * cast(np.ndarray, sum(pushes))
            norm = np.linalg.norm(z)
            z = z * (self.cap / norm) if norm > self.cap else z
            out.append(
                Rows(
                    f"obstacle/link{link}",
                    state.point_jacobian(link_joint_ids[link], nearest.point_a),
                    z,
                )
            )
        return out


@dataclass(frozen=True)
class ArmClearance:
    """The arms kept apart: per pair of bodies (one per arm) within `clearance + influence`,
    one row n_hat^T (J_b - J_a) (the rate the gap opens) asking gain (1/g - 1/influence) of
    the gap g = d - clearance, as eq. 14 asks of obstacles, at most `cap`."""

    clearance: float = 0.0
    gain: float = 0.01
    influence: float = 0.15
    cap: float = 0.3

    def rows(
        self, state: KinematicState, link_joint_ids: list[int], hits: list[Proximity]
    ) -> list[Rows]:
        out = []
        for hit in hits:
            gap = hit.distance - self.clearance
            if gap >= self.influence:
                continue
            J_a = state.point_jacobian(link_joint_ids[hit.a], hit.point_a)
            J_b = state.point_jacobian(link_joint_ids[hit.b], hit.point_b)
            out.append(
                Rows(
                    f"arms/{hit.a}-{hit.b}",
                    (hit.normal @ (J_b - J_a))[None, :],
                    np.array(
                        [min(self.gain * (1.0 / max(gap, 1e-6) - 1.0 / self.influence), self.cap)]
                    ),
                )
            )
        return out


@dataclass(frozen=True)
class JointLimitAvoidance:
    """Joint-limit avoidance (eq. 15): the rows kernels.joint_limit_requests computes, one
    e_i^T per joint whose beneficial velocity matters (Zghal, Dubey & Euler 1990's H)."""

    gain: float = 0.02
    threshold: float = 0.01  # rad/s
    cap: float = 0.3  # rad/s

    def rows(self, q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> list[Rows]:
        J, z = kernels.joint_limit_requests(q, lower, upper, self.gain, self.threshold, self.cap)
        return [Rows("joint_limits", J, z)] if z.size else []


@dataclass(frozen=True)
class AbsolutePose:
    """Eq. 16, six rows: tool `arm` to a world pose, z = gain [p_t - p; log3(R_t R^T)]."""

    arm: int
    target: pin.SE3
    gain: float = 10.0

    def rows(self, state: KinematicState) -> list[Rows]:
        T = state.tool_poses[self.arm]
        error = np.concatenate(
            [self.target.translation - T.translation, pin.log3(self.target.rotation @ T.rotation.T)]
        )
        return [
            Rows(f"absolute_pose/{self.arm}", state.absolute_jacobian(self.arm), self.gain * error)
        ]


@dataclass(frozen=True)
class AbsoluteOrientation:
    """Eq. 16, the three angular rows: z = gain log3(R_t R^T)."""

    arm: int
    target: np.ndarray  # rotation matrix
    gain: float = 10.0

    def rows(self, state: KinematicState) -> list[Rows]:
        R = state.tool_poses[self.arm].rotation
        return [
            Rows(
                f"absolute_orientation/{self.arm}",
                state.absolute_jacobian(self.arm)[3:],
                self.gain * pin.log3(self.target @ R.T),
            )
        ]


@dataclass(frozen=True)
class Pointing:
    """Section 5's two-row constraint: keep the tool axis u = R a parallel to `world_axis` w.
    Rows b_k^T J_w for an orthonormal pair b_1, b_2 perpendicular to u (a rotation about u
    leaves u alone), z_k = gain * angle * b_k . (u x w) / |u x w|."""

    arm: int
    axis: np.ndarray  # in the tool frame
    world_axis: np.ndarray
    gain: float = 10.0

    def error_angle(self, state: KinematicState) -> float:
        u = state.tool_poses[self.arm].rotation @ self.axis
        return math.acos(float(np.clip(u @ self.world_axis, -1.0, 1.0)))

    def rows(self, state: KinematicState) -> list[Rows]:
        J, z = kernels.pointing_rows(
            state.tool_poses[self.arm].rotation,
            self.axis,
            self.world_axis,
            state.absolute_jacobian(self.arm)[3:],
            self.gain,
        )
        return [Rows(f"pointing/{self.arm}", J, z)]


@dataclass(frozen=True)
class Posture:
    """Closed paths (section 5): every joint back towards the start, z = gain (q_0 - q)."""

    reference: np.ndarray
    gain: float = 0.5

    @cached_property
    def _identity(self) -> np.ndarray:
        return np.eye(self.reference.size)

    def rows(self, q: np.ndarray) -> list[Rows]:
        return [Rows("posture", self._identity, self.gain * (self.reference - q))]
