"""Relative task sequences -> reference relative poses and twists over reference time.

Everything is in tool 1's frame: a reference is T_R(tau) (tool 2 in tool 1) with its
feed-forward relative twist [v; w] (v = d p_R / dt, w with dR_R/dt = [w]x R_R), the
quantities J_R maps joint rates to.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin


def pose_error(target: pin.SE3, current: pin.SE3) -> np.ndarray:
    """[p_t - p; log3(R_t R^T)]: the relative twist that closes the gap in unit time."""
    return np.concatenate([target.translation - current.translation, pin.log3(target.rotation @ current.rotation.T)])


def error_norms(target: pin.SE3, current: pin.SE3) -> tuple[float, float]:
    e = pose_error(target, current)
    return float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))


@dataclass(frozen=True)
class _Piece:
    start: pin.SE3
    end: pin.SE3
    rotation_vector: np.ndarray  # log3(R_a^T R_b)
    t0: float
    duration: float


class MoveReference:
    """Straight lines in position and slerp in orientation through the waypoints, each
    piece timed by the slower of its linear and angular speeds."""

    def __init__(self, start: pin.SE3, waypoints: list[pin.SE3], linear_speed: float, angular_speed: float, min_duration: float):
        self.pieces: list[_Piece] = []
        t0 = 0.0
        previous = start
        for waypoint in waypoints:
            phi = pin.log3(previous.rotation.T @ waypoint.rotation)
            length = float(np.linalg.norm(waypoint.translation - previous.translation))
            duration = max(length / linear_speed, float(np.linalg.norm(phi)) / angular_speed, min_duration)
            self.pieces.append(_Piece(previous, waypoint, phi, t0, duration))
            t0 += duration
            previous = waypoint
        self.duration = t0
        self.end = previous
        self.corners = [start] + list(waypoints)

    def _piece(self, tau: float) -> _Piece | None:
        """The piece under way at tau; one landed on its end (to rounding) is done."""
        return next((p for p in self.pieces if tau < p.t0 + p.duration - 1e-9), None)

    def next_break(self, tau: float) -> float:
        """The first waypoint time after tau."""
        piece = self._piece(tau)
        return self.duration if piece is None else piece.t0 + piece.duration

    def at(self, tau: float) -> tuple[pin.SE3, np.ndarray]:
        piece = self._piece(tau)
        if piece is None:
            return self.end, np.zeros(6)
        s = (tau - piece.t0) / piece.duration
        delta = piece.end.translation - piece.start.translation
        pose = pin.SE3(piece.start.rotation @ pin.exp3(s * piece.rotation_vector), piece.start.translation + s * delta)
        twist = np.concatenate([delta, piece.start.rotation @ piece.rotation_vector]) / piece.duration
        return pose, twist


class ScrewReference:
    """Rotation by theta about `axis` through `point`, advancing pitch * theta / 2pi along
    the axis (right-handed for positive turns and pitch): T(theta) = H(theta) T_start."""

    def __init__(self, start: pin.SE3, axis: np.ndarray, point: np.ndarray, pitch: float, turns: float,
                 angular_speed: float, linear_speed: float):
        self.start, self.axis, self.point = start, axis, point
        self.lead = pitch / (2.0 * math.pi)  # advance per radian
        self.total_angle = 2.0 * math.pi * turns
        # Fastest rate keeping both the turning and the origin's speed within their caps.
        radius = float(np.linalg.norm(np.cross(axis, start.translation - point)))
        origin_speed_per_rad = math.hypot(radius, self.lead)
        rate = min(angular_speed, linear_speed / origin_speed_per_rad) if origin_speed_per_rad > 0 else angular_speed
        self.rate = math.copysign(rate, self.total_angle)
        self.duration = abs(self.total_angle) / rate
        self.end = self._pose(self.total_angle)

    def _pose(self, theta: float) -> pin.SE3:
        R = pin.AngleAxis(theta, self.axis).matrix()
        p = self.point + R @ (self.start.translation - self.point) + self.lead * theta * self.axis
        return pin.SE3(R @ self.start.rotation, p)

    def next_break(self, tau: float) -> float:
        return self.duration

    def at(self, tau: float) -> tuple[pin.SE3, np.ndarray]:
        if tau >= self.duration:
            return self.end, np.zeros(6)
        theta = self.rate * tau
        pose = self._pose(theta)
        w = self.rate * self.axis
        v = np.cross(w, pose.translation - self.point) + self.rate * self.lead * self.axis
        return pose, np.concatenate([v, w])

    def advance(self, pose: pin.SE3) -> float:
        """Progress along the axis of a relative pose, from the start (for metrics)."""
        return float(self.axis @ (pose.translation - self.start.translation))
