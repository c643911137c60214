"""A segment's primary tasks, step by step: eq. 9 along a move's or screw's reference,
eq. 10's approach to a goal, or a carry (T_R held, the object along its world path)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from .rotations import follow_rows
from .sequence import MoveReference, ScrewReference, norm3, pose_error
from .step import StepState, Window
from .tasks import ObjectPath, RelativeDistance, RelativePose, RelativePosition, Task


class Follow:
    """A move or a screw: J_R qdot = the reference's secant twist over the coming step plus
    the feedback gains (1/s) times the error to its pose at the step's start (`error`)."""

    def __init__(self, reference: MoveReference | ScrewReference, gains: np.ndarray):
        self.reference, self.goal, self.gains = reference, reference.end, gains
        self.tau_ahead, self.ahead = -1.0, reference.end_arrays  # the last sample ahead, (R, p)
        self.error = np.zeros(6)

    def window(self, step: float, tau: float) -> Window:
        if tau < self.reference.duration:
            return Window(step, tau, self.reference.next_break(tau))
        return Window(step, tau)

    def primary(self, state: StepState, window: Window, seconds: float, goal_error) -> list[Task]:
        tau = window.tau
        # The sample ahead of the last step is this step's target when the step advanced the
        # reference by a whole step (most steps).
        target = self.ahead if tau == self.tau_ahead else self.reference.pose_arrays(tau)
        self.tau_ahead = min(tau + seconds, window.next_break)
        self.ahead = self.reference.pose_arrays(self.tau_ahead)
        T_R = state.relative_pose
        feedforward, self.error, feedback = follow_rows(
            *self.ahead, *target, T_R.rotation, T_R.translation, seconds, self.gains
        )
        return [RelativePose(feedforward, feedback, window.tracking)]


class Approach:
    """Eq. 10's rates towards a goal pose: the distance, rotation and position errors closed
    at one common rate (the gains, 1/s, capped by the speeds), so they finish together."""

    def __init__(
        self,
        goal: pin.SE3,
        linear_speed: float,
        angular_speed: float,
        position_gain: float,
        orientation_gain: float,
    ):
        self.goal, self.linear_speed, self.angular_speed = goal, linear_speed, angular_speed
        self.position_gain, self.orientation_gain = position_gain, orientation_gain
        self.target_distance = float(np.linalg.norm(goal.translation))
        self.last_rotation: np.ndarray | None = None
        self.closing = 0.0  # the last step's commanded rate of closing (1/demand), 0..1

    def window(self, step: float, tau: float) -> Window:
        return Window(step, tau)

    def primary(self, state: StepState, window: Window, seconds: float, goal_error) -> list[Task]:
        error = goal_error.copy()
        # A half turn has two directions: keep the one under way.
        if (
            self.last_rotation is not None
            and np.linalg.norm(error[3:]) > math.pi - 0.05
            and error[3:] @ self.last_rotation < 0
        ):
            error[3:] = -error[3:]
        self.last_rotation = error[3:]
        distance = float(np.linalg.norm(state.relative_pose.translation))
        d_dot = self.position_gain * (self.target_distance - distance)
        omega = self.orientation_gain * error[3:]
        linear = self.position_gain * error[:3]
        demand = max(
            abs(d_dot) / self.linear_speed,
            float(np.linalg.norm(linear)) / self.linear_speed,
            float(np.linalg.norm(omega)) / self.angular_speed,
            1.0,
        )
        rates = np.concatenate([[d_dot], omega]) / demand
        self.closing = 1.0 / demand
        return [RelativeDistance(rates), RelativePosition(linear / demand)]

    def commanded_progress(self, position_error: float, orientation_error: float) -> float:
        """How much the errors (m, rad; 0.1 m per rad) would shrink per second at the rates
        the last step commanded."""
        return self.closing * (
            self.position_gain * position_error + 0.1 * self.orientation_gain * orientation_error
        )


class Carry:
    """Both hands carry the object: T_R held at its start (J_R qdot = gains x its drift, no
    feed-forward), and the object's frame along its world reference the way Follow follows
    T_R's (secant twist plus feedback, in the world frame), one level below."""

    def __init__(
        self,
        hold: pin.SE3,
        offset: pin.SE3,
        reference: MoveReference,
        gains: np.ndarray,
    ):
        self.hold = hold
        self.hold_arrays = (np.ascontiguousarray(hold.rotation), hold.translation.copy())
        self.offset, self.reference, self.gains = offset, reference, gains
        self.goal = reference.end  # the object's last waypoint, in the world
        self.tau_ahead, self.ahead = -1.0, reference.end_arrays
        self.error = np.zeros(6)  # the larger of the hold's and the object's tracking errors

    def window(self, step: float, tau: float) -> Window:
        if tau < self.reference.duration:
            return Window(step, tau, self.reference.next_break(tau))
        return Window(step, tau)

    def object_pose(self, state: StepState) -> pin.SE3:
        return state.tool_poses[0] * self.offset

    def goal_errors(self, state: StepState) -> tuple[np.ndarray, np.ndarray]:
        """The object's pose error to its last waypoint (world) and T_R's drift from its hold."""
        return pose_error(self.goal, self.object_pose(state)), pose_error(
            self.hold, state.relative_pose
        )

    def primary(self, state: StepState, window: Window, seconds: float, goal_error) -> list[Task]:
        tau = window.tau
        target = self.ahead if tau == self.tau_ahead else self.reference.pose_arrays(tau)
        self.tau_ahead = min(tau + seconds, window.next_break)
        self.ahead = self.reference.pose_arrays(self.tau_ahead)
        carried = self.object_pose(state)
        feedforward, drift, feedback = follow_rows(
            *self.ahead,
            *target,
            np.ascontiguousarray(carried.rotation),
            carried.translation,
            seconds,
            self.gains,
        )
        T_R = state.relative_pose
        _, hold_error, hold_feedback = follow_rows(
            *self.hold_arrays, *self.hold_arrays, T_R.rotation, T_R.translation, seconds, self.gains
        )
        self.error = np.concatenate(
            [
                max(drift[:3], hold_error[:3], key=norm3),
                max(drift[3:], hold_error[3:], key=norm3),
            ]
        )
        return [
            RelativePose(np.zeros(6), hold_feedback, tracking=False),
            ObjectPath(self.offset.translation, feedforward, feedback, window.tracking),
        ]
