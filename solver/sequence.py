"""Relative task sequences -> reference relative poses and twists over reference time.

Everything is in tool 1's frame: a reference is T_R(tau) (tool 2 in tool 1) with its
feed-forward relative twist [v; w] (v = d p_R / dt, w with dR_R/dt = [w]x R_R), the
quantities J_R maps joint rates to.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pinocchio as pin
from numba import njit

from . import rotations
from .jacobians import cross
from .rotations import exp3


def pose_error(target: pin.SE3, current: pin.SE3) -> np.ndarray:
    """[p_t - p; log3(R_t R^T)]: the relative twist that closes the gap in unit time."""
    return rotations.pose_error(
        target.rotation, target.translation, current.rotation, current.translation
    )


def norm3(v: np.ndarray) -> float:
    """|v| of a 3-vector (np.linalg.norm costs more than the arithmetic in the step loop)."""
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def error_norms(target: pin.SE3, current: pin.SE3) -> tuple[float, float]:
    e = pose_error(target, current)
    return norm3(e[:3]), norm3(e[3:])


@dataclass(frozen=True)
class TimeLaw:
    """Progress u(t) along a leg of `length` (in seconds at cruise), at unit cruise rate,
    speeding up and slowing down at `acceleration` (1/s): a trapezoid, or a triangle when
    the leg is too short to reach cruise. Starts and ends at rest."""

    length: float
    acceleration: float

    @cached_property
    def ramp(self) -> float:
        return min(1.0 / self.acceleration, math.sqrt(self.length / self.acceleration))

    @cached_property
    def duration(self) -> float:
        peak = self.acceleration * self.ramp
        return 2 * self.ramp + (self.length - peak * self.ramp) / peak if peak > 0 else 0.0

    def at(self, t: float) -> tuple[float, float]:
        """(u, du/dt)."""
        a, ramp, total = self.acceleration, self.ramp, self.duration
        peak = a * ramp
        if t <= 0.0:
            return 0.0, 0.0
        if t >= total:
            return self.length, 0.0
        if t < ramp:
            return 0.5 * a * t * t, a * t
        if t <= total - ramp:
            return 0.5 * peak * ramp + peak * (t - ramp), peak
        left = total - t
        return self.length - 0.5 * a * left * left, a * left


class _FromStart:
    """The start pose's rotation and translation as arrays, read once (pin.SE3's accessors
    copy on every read)."""

    start: pin.SE3

    @cached_property
    def start_rotation(self) -> np.ndarray:
        return self.start.rotation

    @cached_property
    def start_translation(self) -> np.ndarray:
        return self.start.translation


@dataclass(frozen=True)
class _Leg(_FromStart):
    start: pin.SE3
    end: pin.SE3
    rotation_vector: np.ndarray  # log3(R_a^T R_b)
    t0: float
    duration: float
    law: TimeLaw

    @cached_property
    def delta(self) -> np.ndarray:
        """The leg's displacement, end less start (m)."""
        return self.end.translation - self.start.translation

    def pose(self, fraction: float) -> pin.SE3:
        """The pose a fraction of the way along: straight in position, slerp in rotation."""
        return pin.SE3(*self.pose_arrays(fraction))

    def pose_arrays(self, fraction: float) -> tuple[np.ndarray, np.ndarray]:
        return _leg_pose(
            self.start_rotation, self.start_translation, self.rotation_vector, self.delta, fraction
        )


@njit(cache=True)
def _leg_pose(R0, p0, rotation_vector, delta, fraction):
    return R0 @ exp3(fraction * rotation_vector), p0 + fraction * delta


class MoveReference:
    """Straight lines in position and slerp in orientation through the waypoints, each
    leg at the slower of its linear and angular speeds, starting and stopping at each
    waypoint with a trapezoidal time law (`acceleration`: how many times the cruise speed
    per second it gains), so corners are exact and no joint is asked to jump."""

    def __init__(
        self,
        start: pin.SE3,
        waypoints: list[pin.SE3],
        linear_speed: float,
        angular_speed: float,
        min_duration: float,
        acceleration: float = 5.0,
    ):
        self.legs: list[_Leg] = []
        t0 = 0.0
        previous = start
        for waypoint in waypoints:
            phi = pin.log3(previous.rotation.T @ waypoint.rotation)
            length = float(np.linalg.norm(waypoint.translation - previous.translation))
            cruise_time = max(
                length / linear_speed, float(np.linalg.norm(phi)) / angular_speed, min_duration
            )
            law = TimeLaw(cruise_time, acceleration)
            self.legs.append(_Leg(previous, waypoint, phi, t0, law.duration, law))
            t0 += law.duration
            previous = waypoint
        self.duration = t0
        self.end = previous

    def _leg(self, tau: float) -> _Leg | None:
        """The leg under way at tau; one landed on its end (to rounding) is done."""
        k = bisect.bisect_right(self._leg_ends, tau)  # the first leg ending after tau
        return self.legs[k] if k < len(self.legs) else None

    @cached_property
    def _leg_ends(self) -> list[float]:
        return [leg.t0 + leg.duration - 1e-9 for leg in self.legs]

    def next_break(self, tau: float) -> float:
        """The first waypoint time after tau."""
        leg = self._leg(tau)
        return self.duration if leg is None else leg.t0 + leg.duration

    def pose(self, tau: float) -> pin.SE3:
        """T_R(tau) alone (what the planner follows; `at` adds the twist)."""
        leg = self._leg(tau)
        if leg is None:
            return self.end
        return leg.pose(leg.law.at(tau - leg.t0)[0] / leg.law.length)

    def pose_arrays(self, tau: float) -> tuple[np.ndarray, np.ndarray]:
        """T_R(tau) as (R, p), for the step loop."""
        leg = self._leg(tau)
        if leg is None:
            return self.end_arrays
        return leg.pose_arrays(leg.law.at(tau - leg.t0)[0] / leg.law.length)

    @cached_property
    def end_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """C-ordered, as the poses the kernels make (one compiled signature for all)."""
        return np.ascontiguousarray(self.end.rotation), self.end.translation

    def cruise_position(self, tau: np.ndarray) -> np.ndarray:
        """How far along the reference is at each tau, in seconds at its cruise speeds: the
        legs before, each its full cruise time, and the time law's progress on the current
        one (the ramps' time left out). Never decreasing."""
        out = np.empty(len(tau))
        for k, t in enumerate(tau):
            before = 0.0
            for leg in self.legs:
                if t < leg.t0 + leg.duration or leg is self.legs[-1]:
                    out[k] = before + leg.law.at(t - leg.t0)[0]
                    break
                before += leg.law.length
        return out

    def at(self, tau: float) -> tuple[pin.SE3, np.ndarray]:
        leg = self._leg(tau)
        if leg is None:
            return self.end, np.zeros(6)
        u, rate = leg.law.at(tau - leg.t0)
        twist = np.concatenate([leg.delta, leg.start_rotation @ leg.rotation_vector])
        return leg.pose(u / leg.law.length), twist * (rate / leg.law.length)


class ScrewReference(_FromStart):
    """Rotation by theta about `axis` through `point`, advancing pitch * theta / 2pi along
    the axis (right-handed for positive turns and pitch): T(theta) = H(theta) T_start."""

    def __init__(
        self,
        start: pin.SE3,
        axis: np.ndarray,
        point: np.ndarray,
        pitch: float,
        turns: float,
        angular_speed: float,
        linear_speed: float,
        acceleration: float = 5.0,
    ):
        self.start, self.axis, self.point = start, axis, point
        self.lead = pitch / (2.0 * math.pi)  # advance per radian
        self.total_angle = 2.0 * math.pi * turns
        # Fastest rate keeping both the turning and the origin's speed within their caps.
        radius = float(np.linalg.norm(cross(axis, start.translation - point)))
        origin_speed_per_rad = math.hypot(radius, self.lead)
        rate = (
            min(angular_speed, linear_speed / origin_speed_per_rad)
            if origin_speed_per_rad > 0
            else angular_speed
        )
        self.rate = math.copysign(rate, self.total_angle)  # the thread rate, kept between the ramps
        self.law = TimeLaw(abs(self.total_angle) / rate, acceleration)
        self.duration = self.law.duration
        self.end = self._pose(self.total_angle)

    def _pose(self, theta: float) -> pin.SE3:
        return pin.SE3(*self._pose_arrays(theta))

    def _pose_arrays(self, theta: float) -> tuple[np.ndarray, np.ndarray]:
        return _screw_pose(
            self.axis, self.point, self.start_rotation, self.start_translation, self.lead, theta
        )

    @cached_property
    def end_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """C-ordered, as the poses the kernels make (one compiled signature for all)."""
        return np.ascontiguousarray(self.end.rotation), self.end.translation

    def next_break(self, tau: float) -> float:
        return self.duration

    def pose(self, tau: float) -> pin.SE3:
        """T_R(tau) alone (what the planner follows; `at` adds the twist)."""
        if tau >= self.duration:
            return self.end
        return self._pose(self.rate * self.law.at(tau)[0])

    def pose_arrays(self, tau: float) -> tuple[np.ndarray, np.ndarray]:
        """T_R(tau) as (R, p), for the step loop."""
        if tau >= self.duration:
            return self.end_arrays
        return self._pose_arrays(self.rate * self.law.at(tau)[0])

    def cruise_position(self, tau: np.ndarray) -> np.ndarray:
        """How far along the thread the reference is at each tau, in seconds at the thread
        rate (the ramps' time left out)."""
        return np.array([self.law.at(float(t))[0] for t in tau])

    def at(self, tau: float) -> tuple[pin.SE3, np.ndarray]:
        if tau >= self.duration:
            return self.end, np.zeros(6)
        u, u_dot = self.law.at(tau)
        theta, theta_dot = self.rate * u, self.rate * u_dot
        pose = self._pose(theta)
        w = theta_dot * self.axis
        v = cross(w, pose.translation - self.point) + theta_dot * self.lead * self.axis
        return pose, np.concatenate([v, w])


@njit(cache=True)
def _screw_pose(axis, point, R0, p0, lead, theta):
    """H(theta) T_start: rotation by theta about the axis through `point`, advanced lead * theta
    along it."""
    R = exp3(theta * axis)
    return R @ R0, point + R @ (p0 - point) + lead * theta * axis
