"""What "succeeded" promises (API.md v1.1), checked on the returned trajectory itself.

The verifier stands after timing and is the only place that may call a plan succeeded. It
rebuilds the commanded relative path from the request alone (the straight lines and slerps
of a move, the helix of a screw, the goal of an approach), never from the planner's
references, and reads the returned samples through the interpolant a controller uses
between them (ROS 2's joint_trajectory_controller: a quintic when positions, velocities and
accelerations are all given), on a probe ten times denser than the samples. At every probe
point: T_R (by forward kinematics) within `tolerances.path` of the commanded path, the joint
position limits (hqp mode), and no collision; on that reading at 1 kHz the velocity,
acceleration and jerk limits; at every task end, rest exactly at its goal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from numba import njit

from .clearance import Clearance
from .errors import NO_DEADLINE, Deadline
from .quintic import worst_rates
from .workcell import Workcell

PROBE_DENSITY = 10  # probe points per sample interval
SAMPLE_CHUNK = 64  # samples read at a time (a collision stops the reading)
LIMIT_ROUNDING = (
    1e-9  # rad (or m): what a joint may sit past its limit by rounding alone, at a sample
)
# Between samples: what the controller's quintic may swing past a limit a joint arrives on
# (its end accelerations are the samples' mean accelerations); far below encoder resolution.
INTERPOLATION_ALLOWANCE = 1e-6
RATE_ROUNDING = 1e-9  # relative: the same for velocity and acceleration limits


# -- rotations on stacks of matrices -----------------------------------------------------
def _skew(u: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])


def _rotations_about(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """exp([axis]x angle) for each angle (axis a unit vector): Rodrigues' formula."""
    K = _skew(axis)
    return (
        np.eye(3)
        + np.sin(angles)[:, None, None] * K
        + (1.0 - np.cos(angles))[:, None, None] * (K @ K)
    )


def _vee_and_cosine(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For rotations M = exp([u]x theta): sin(theta) u and cos(theta)."""
    vee = 0.5 * np.stack(
        [M[:, 2, 1] - M[:, 1, 2], M[:, 0, 2] - M[:, 2, 0], M[:, 1, 0] - M[:, 0, 1]], axis=1
    )
    cosine = 0.5 * (np.trace(M, axis1=1, axis2=2) - 1.0)
    return vee, cosine


def rotation_angles(M: np.ndarray) -> np.ndarray:
    """The angle of each rotation in M (P, 3, 3), accurate near 0 and pi."""
    vee, cosine = _vee_and_cosine(M)
    return np.arctan2(np.linalg.norm(vee, axis=1), cosine)


def rotation_logs(M: np.ndarray) -> np.ndarray:
    """log3 of each rotation (P, 3): theta u, with the axis from the symmetric part near pi."""
    vee, cosine = _vee_and_cosine(M)
    sine = np.linalg.norm(vee, axis=1)
    theta = np.arctan2(sine, cosine)
    out = vee * np.where(sine > 1e-12, theta / np.maximum(sine, 1e-300), 1.0)[:, None]
    near_pi = theta > math.pi - 1e-3
    if np.any(near_pi):  # M + M^T = 2 cos I + 2 (1 - cos) u u^T
        for k in np.flatnonzero(near_pi):
            B = (M[k] + M[k].T) / 2 - cosine[k] * np.eye(3)
            column = int(np.argmax(np.diag(B)))
            u = B[:, column] / math.sqrt(max(B[column, column], 1e-300))
            if u @ vee[k] < 0:
                u = -u
            out[k] = theta[k] * u / np.linalg.norm(u)
    return out


def _rotation_errors(target: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Angles between target (P, 3, 3) or (3, 3) rotations and R (P, 3, 3)."""
    return rotation_angles(np.swapaxes(target, -1, -2) @ R)


# -- the commanded relative path, from the request alone --------------------------------
@dataclass(frozen=True)
class PathTolerance:
    position: float = 5e-4
    orientation: float = 1e-3


class CommandedMove:
    """A move: from the start pose through the waypoints, straight lines in position and
    slerps in orientation, both on one parameter per piece."""

    def __init__(self, start: pin.SE3, waypoints: list[pin.SE3]):
        self.pieces = []
        previous = start
        for waypoint in waypoints:
            phi = pin.log3(previous.rotation.T @ waypoint.rotation)
            angle = float(np.linalg.norm(phi))
            self.pieces.append(
                (
                    previous.translation.copy(),
                    waypoint.translation - previous.translation,
                    previous.rotation.copy(),
                    phi / angle if angle > 1e-12 else None,
                    angle,
                )
            )
            previous = waypoint
        self.end = previous

    def deviation(
        self,
        R: np.ndarray,
        p: np.ndarray,
        tolerance: PathTolerance,
        deadline: Deadline = NO_DEADLINE,
        tool: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(position, orientation) distance of each pose from the path at the path point
        that best fits both (least max(position / tol, orientation / tol)), tried at the
        position's projection, the orientation's and their midpoint of every piece: an upper
        bound on the true distance, within rounding of it where the pose is near the path.
        Every piece against every pose: a long move of many short pieces costs pieces x
        poses, so the request's deadline is checked as the pieces go."""
        count = len(p)
        best = np.full(count, np.inf)
        best_position, best_orientation = np.full(count, np.inf), np.full(count, np.inf)
        everyone = np.arange(count)
        for w, piece in enumerate(self.pieces):
            if w % 16 == 0:
                deadline.check()
            self._score(piece, R, p, tolerance, everyone, best, best_position, best_orientation)
        return best_position, best_orientation

    @staticmethod
    def _score(
        piece,
        R: np.ndarray,
        p: np.ndarray,
        tolerance: PathTolerance,
        rows: np.ndarray,
        best: np.ndarray,
        best_position: np.ndarray,
        best_orientation: np.ndarray,
    ) -> None:
        """The best of the piece's candidate points for the poses `rows`, kept where better."""
        start, delta, start_rotation, axis, angle = piece
        count = len(p)
        length2 = float(delta @ delta)
        candidates = []
        if length2 > 1e-18:
            candidates.append(np.clip((p - start) @ delta / length2, 0.0, 1.0))
        if axis is not None:
            logs = rotation_logs(start_rotation.T @ R)
            candidates.append(np.clip(logs @ axis / angle, 0.0, 1.0))
        if len(candidates) == 2:
            candidates.append(0.5 * (candidates[0] + candidates[1]))
        if not candidates:
            candidates.append(np.zeros(count))
        for s in candidates:
            position = np.linalg.norm(p - (start + s[:, None] * delta), axis=1)
            if axis is None:
                orientation = _rotation_errors(start_rotation, R)
            else:
                orientation = _rotation_errors(
                    start_rotation @ _rotations_about(axis, s * angle), R
                )
            score = np.maximum(position / tolerance.position, orientation / tolerance.orientation)
            better = score < best[rows]
            target = rows[better]
            best[target], best_position[target], best_orientation[target] = (
                score[better],
                position[better],
                orientation[better],
            )


class CommandedScrew:
    """A screw: T(theta) = H(theta) T_start, H the rotation by theta about `axis` through
    `point` with an advance of pitch / 2pi per radian along it, theta from 0 to 2pi turns."""

    def __init__(
        self, start: pin.SE3, axis: np.ndarray, point: np.ndarray, pitch: float, turns: float
    ):
        self.start, self.axis, self.point = start, np.asarray(axis, float), np.asarray(point, float)
        self.lead = pitch / (2.0 * math.pi)
        self.total = 2.0 * math.pi * turns
        self.end = self.pose(self.total)
        offset = start.translation - self.point
        self.radial = offset - (offset @ self.axis) * self.axis  # the start's offset from the axis

    def pose(self, theta: float) -> pin.SE3:
        H = pin.AngleAxis(theta, self.axis).matrix()
        return pin.SE3(
            H @ self.start.rotation,
            self.point + H @ (self.start.translation - self.point) + self.lead * theta * self.axis,
        )

    def _clamped(self, theta: np.ndarray) -> np.ndarray:
        return np.clip(theta, min(0.0, self.total), max(0.0, self.total))

    def deviation(
        self,
        R: np.ndarray,
        p: np.ndarray,
        tolerance: PathTolerance,
        deadline: Deadline = NO_DEADLINE,
        tool: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """As CommandedMove.deviation, over the helix: theta read from the orientation (the
        turn about the axis, unwrapped along the probe, which is in time order), from the
        position (the axial advance, or the angle about the axis) and their midpoint."""
        a = self.axis
        vee, cosine = _vee_and_cosine(R @ self.start.rotation.T)
        candidates = [self._clamped(np.unwrap(np.arctan2(vee @ a, cosine)))]
        radius = float(np.linalg.norm(self.radial))
        if radius > 1e-4:
            offset = p - self.point
            radial = offset - (offset @ a)[:, None] * a
            turn = np.arctan2(np.cross(self.radial, radial) @ a, radial @ self.radial)
            unwrapped = np.unwrap(turn)
            candidates.append(
                self._clamped(
                    unwrapped
                    + 2.0 * math.pi * np.round((candidates[0] - unwrapped) / (2.0 * math.pi))
                )
            )
        elif abs(self.lead) > 1e-9:
            candidates.append(self._clamped((p - self.start.translation) @ a / self.lead))
        if len(candidates) == 2:
            candidates.append(0.5 * (candidates[0] + candidates[1]))
        count = len(p)
        best = np.full(count, np.inf)
        best_position, best_orientation = np.full(count, np.inf), np.full(count, np.inf)
        start_offset = self.start.translation - self.point
        for theta in candidates:
            H = _rotations_about(a, theta)
            position = np.linalg.norm(
                p - (self.point + H @ start_offset + (self.lead * theta)[:, None] * a), axis=1
            )
            orientation = _rotation_errors(H @ self.start.rotation, R)
            score = np.maximum(position / tolerance.position, orientation / tolerance.orientation)
            better = score < best
            best[better], best_position[better], best_orientation[better] = (
                score[better],
                position[better],
                orientation[better],
            )
        return best_position, best_orientation


class CommandedGoal:
    """An approach: only its goal is commanded (eq. 10 picks the way there)."""

    def __init__(self, target: pin.SE3):
        self.end = target

    def deviation(self, R, p, tolerance, deadline=NO_DEADLINE, tool=None):
        return None


class CommandedCarry:
    """A carry: T_R held where the task starts, and the object's frame (`offset` in tool
    1's frame) along straight lines and slerps through its world waypoints."""

    def __init__(self, hold: pin.SE3, offset: pin.SE3, start: pin.SE3, waypoints: list[pin.SE3]):
        self.end, self.offset = hold, offset  # end: T_R's, at every point of the task
        self.path = CommandedMove(start, waypoints)  # the object's, in the world
        self.object_end = self.path.end

    def object_poses(self, tool: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        R1, p1 = tool
        return R1 @ self.offset.rotation, p1 + R1 @ self.offset.translation

    def deviation(
        self,
        R: np.ndarray,
        p: np.ndarray,
        tolerance: PathTolerance,
        deadline: Deadline = NO_DEADLINE,
        tool: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The larger of T_R's distance from its hold and the object's from its world path
        (CommandedMove's), per pose; `tool`: tool 1's world rotations and positions."""
        assert tool is not None
        position, orientation = self.path.deviation(*self.object_poses(tool), tolerance, deadline)
        hold = self.end
        drift = np.linalg.norm(p - hold.translation, axis=1)
        turn = rotation_angles(hold.rotation.T @ R)
        return np.maximum(position, drift), np.maximum(orientation, turn)


Commanded = CommandedMove | CommandedScrew | CommandedGoal | CommandedCarry


# -- the interpolant between samples ----------------------------------------------------
def quintic_probe(
    times: np.ndarray,
    q: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    first: int,
    last: int,
    density: int = PROBE_DENSITY,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, q, interval index) on `density` points per sample interval from sample `first` to
    `last` (both included), through the quintic Hermite each interval's end samples define
    (positions, velocities and accelerations), as joint_trajectory_controller interpolates."""
    if last <= first:
        return times[first : first + 1], q[first : first + 1], np.array([first])
    u = np.arange(density) / density
    u2, u3 = u * u, u * u * u
    u4, u5 = u3 * u, u3 * u2
    basis = np.stack(
        [
            1 - 10 * u3 + 15 * u4 - 6 * u5,
            u - 6 * u3 + 8 * u4 - 3 * u5,
            0.5 * u2 - 1.5 * u3 + 1.5 * u4 - 0.5 * u5,
            0.5 * u3 - u4 + 0.5 * u5,
            -4 * u3 + 7 * u4 - 3 * u5,
            10 * u3 - 15 * u4 + 6 * u5,
        ]
    )  # (6, D)
    k = np.arange(first, last)
    h = (times[k + 1] - times[k])[:, None]  # (I, 1)
    terms = np.stack(
        [q[k], v[k] * h, a[k] * h * h, a[k + 1] * h * h, v[k + 1] * h, q[k + 1]]
    )  # (6, I, N)
    probe = np.einsum("cd,cin->idn", basis, terms).reshape(-1, q.shape[1])
    t = (times[k][:, None] + h * u[None, :]).ravel()
    interval = np.repeat(k, density)
    return np.append(t, times[last]), np.vstack([probe, q[last]]), np.append(interval, last)


# -- the check ---------------------------------------------------------------------------
@dataclass(frozen=True)
class CheckedSegment:
    """One segment of the returned trajectory, as the verifier reads it."""

    task: int  # -1: recovery
    first: int  # sample indices
    last: int
    commanded: Commanded | None  # None: recovery (no relative path is commanded)
    complete: bool  # the task ran to its end (False: a failed plan's cut last segment)


@dataclass(frozen=True)
class Violation:
    kind: str
    segment: int  # index into the checked segments
    time: float
    detail: str


@dataclass
class Verdict:
    violation: Violation | None
    max_path_deviation: tuple[float, float] | None
    max_joint_limit_violation: float
    min_obstacle_distance: float | None
    min_arm_distance: float
    min_self_distance: float | None = None  # None: self pairs not checked
    sample_relative_poses: list[pin.SE3] = field(default_factory=list)


@njit(cache=True)
def _bounded_since(Q, k, last, reach, arm_of_body, distances, least):
    """distances[k] = distances[last] less how far each kind of pair (obstacle, arm, self)
    can have closed for the joint travels |Q[k] - Q[last]|, from the most any body of each
    arm (and of a shared torso) can have moved (travel @ reach per body, each group's
    largest): one body's move for an obstacle pair, both arms' for an arm pair, and for a
    self pair the distal body's move relative to the proximal one, which only the joints
    between them make (within its own move). True when every kind then stays above zero
    and above the least distance measured (the row can be neither a collision nor a
    minimum)."""
    moved = np.zeros(3)
    for b in range(reach.shape[1]):
        total = 0.0
        for j in range(Q.shape[1]):
            total += abs(Q[k, j] - Q[last, j]) * reach[j, b]
        arm = arm_of_body[b]
        if total > moved[arm]:
            moved[arm] = total
    one = max(moved[0], moved[1], moved[2])
    shrink = (one, moved[0] + moved[1], one)
    bounded = True
    for kind in range(3):
        distances[k, kind] = distances[last, kind] - shrink[kind]
        if distances[k, kind] < math.inf and not distances[k, kind] > max(least[kind], 0.0):
            bounded = False  # (a kind with no pairs, inf, bounds nothing)
    return bounded


class Verifier:
    def __init__(
        self,
        workcell: Workcell,
        clearance: Clearance,
        tolerance: PathTolerance,
        goal_tolerance: tuple[float, float],
        hard_position_limits: bool,
        velocity_limit: np.ndarray | None,
        acceleration_limit: np.ndarray | None,
        jerk_limit: np.ndarray | None = None,
    ):
        """`velocity_limit` / `acceleration_limit` (already scaled) None: the timing is not
        promised (the integration view): neither the rate limits nor rest at task ends.
        `jerk_limit`: inf where a joint has none."""
        self.workcell, self.clearance, self.tolerance = workcell, clearance, tolerance
        self.goal_tolerance = goal_tolerance
        self.hard_position_limits = hard_position_limits
        self.velocity_limit, self.acceleration_limit = velocity_limit, acceleration_limit
        self.jerk_limit = jerk_limit
        self._reach = self._body_reach()
        self.tools = True  # whether _relative returns tool 1's poses (a carry's path needs them)
        self._arm_of_body = np.array([body.arm for body in clearance.links], dtype=np.int64)

    def _body_reach(self) -> np.ndarray:
        """(N, bodies): how far a point of each body can be from each joint's axis, bounded
        by the link lengths between them: a joint moving by dq moves the body by at most
        dq times this (prismatic: dq)."""
        wc = self.workcell
        reach = np.zeros((wc.dof, len(self.clearance.links)))
        order = [*wc.shared_joint_ids, *(j for ids in wc.arm_joint_ids for j in ids)]
        column_of_joint = {joint_id: c for c, joint_id in enumerate(order)}
        for b, body in enumerate(self.clearance.links):
            if body.joint_id == 0:  # fixed to the world (a base link's shape)
                continue
            ids = wc.chain_joint_ids(body.arm)
            center = body.local.translation if body.center is None else body.local.act(body.center)
            extent = float(np.linalg.norm(center)) + body.half_length + body.radius
            position = ids.index(body.joint_id)
            for i in range(position, -1, -1):
                joint_id = ids[i]
                c = column_of_joint[joint_id]
                if wc.joint_kinds[c] == "prismatic":
                    reach[c, b] = 1.0
                    extent += float(
                        max(abs(wc.lower[c]), abs(wc.upper[c]))
                    )  # its stroke lengthens the arm
                else:
                    reach[c, b] = extent
                extent += float(np.linalg.norm(wc.model.jointPlacements[joint_id].translation))
        return reach

    def _relative(self, Q: np.ndarray, with_clearance: bool, deadline: Deadline):
        """T_R at each row of Q (rotations, positions), tool 1's world pose (the same), and
        when asked the least distance of each kind (count x 3: obstacle, arm, self; inf
        where a kind is absent): lower bounds, negative exactly at a collision
        (collision_distances). A row is measured
        unless the last measured row, less how far the bodies can have moved since (the
        joints' travel times each body's reach), already bounds it above zero and above the
        least distance measured: it can be neither a collision nor the minimum."""
        wc, clearance = self.workcell, self.clearance
        model, data = wc.model, wc.data
        f1, f2 = wc.tool_frame_ids
        count = len(Q)
        T_R, T_1 = np.empty((count, 4, 4)), np.empty((count, 4, 4))
        distances = np.full((count, 3), np.inf)
        forward, placement = pin.forwardKinematics, pin.updateFramePlacement
        last, least = -1, np.full(3, np.inf)
        reach, arm_of_body, tools = self._reach, self._arm_of_body, self.tools
        for k in range(count):
            if k % 256 == 0:
                deadline.check()
            forward(model, data, Q[k])
            tool = placement(model, data, f1)
            if tools:
                T_1[k] = tool.homogeneous
            T_R[k] = tool.actInv(placement(model, data, f2)).homogeneous
            if not with_clearance:
                continue
            if last >= 0 and _bounded_since(Q, k, last, reach, arm_of_body, distances, least):
                continue
            distances[k] = [math.inf if d is None else d for d in clearance.collision_distances()]
            last = k
            least = np.minimum(least, distances[k])
        return T_R[:, :3, :3], T_R[:, :3, 3], distances, (T_1[:, :3, :3], T_1[:, :3, 3])

    def check(
        self,
        times: np.ndarray,
        q: np.ndarray,
        v: np.ndarray,
        a: np.ndarray,
        segments: list[CheckedSegment],
        deadline: Deadline = NO_DEADLINE,
    ) -> Verdict:
        """Segment by segment, in time order, up to the first segment that breaks a promise
        (its earliest violation is the verdict's: nothing after it is returned anyway)."""
        self.tools = any(isinstance(s.commanded, CommandedCarry) for s in segments)
        reading = _Reading(self, times, q, v, a, deadline)
        violation = None
        for index, segment in enumerate(segments):
            deadline.check()
            violations = reading.segment(index, segment)
            if violations:
                violation = min(violations, key=lambda x: x.time)
                break
        return reading.verdict(violation)

    def rate_violations(
        self, times: np.ndarray, q: np.ndarray, v: np.ndarray, a: np.ndarray, first: int, last: int
    ) -> list[tuple[float, str, str]]:
        """(time, kind, detail) of the first point past its velocity, acceleration and jerk
        limit (x the scales) on the controller's reading of samples first..last: the quintic
        between samples at 1 kHz (solver/quintic.py)."""
        if self.velocity_limit is None or self.acceleration_limit is None:
            return []
        reading = worst_rates(
            times,
            q,
            v,
            a,
            self.velocity_limit,
            self.acceleration_limit,
            self.jerk_limit,
            first,
            last,
            threshold=1.0 + RATE_ROUNDING,
        )
        limits = {
            "velocity": self.velocity_limit,
            "acceleration": self.acceleration_limit,
            "jerk": self.jerk_limit,
        }
        out = []
        for name, (time, j, value) in reading.first_over.items():
            limit = limits[name]
            assert limit is not None
            out.append(
                (
                    time,
                    "joint_limits",
                    f"{self.workcell.joint_names[j]} {name} {value:.6g} past its limit "
                    f"{limit[j]:.6g}",
                )
            )
        return out

    def _needs_clearance(
        self,
        distances: np.ndarray,
        Q: np.ndarray,
        segment: CheckedSegment,
    ) -> np.ndarray:
        """Probe points between samples where a collision cannot be ruled out from the
        samples' distances: where a body may have moved (by the joints' travel times the
        link lengths) more than the clearance of the sample before."""
        if segment.last <= segment.first:
            return np.zeros(0, dtype=int)
        D = PROBE_DENSITY
        count = segment.last - segment.first
        Qi = Q[: count * D].reshape(count, D, -1)
        travel = (
            np.abs(np.diff(np.concatenate([Qi, Q[D::D][:count, None, :]], axis=1), axis=1)).sum(
                axis=1
            )
            * 1.1
        )  # (I, N)
        moved = travel @ self._reach  # (I, bodies): bound on each body's displacement
        arms = np.array([body.arm for body in self.clearance.links])
        per_arm = np.stack([moved[:, arms == k].max(axis=1, initial=0.0) for k in range(3)], axis=1)
        one = per_arm.max(axis=1)
        shrink = np.stack([one, per_arm[:, :2].sum(axis=1), one], axis=1)  # as _bounded_since
        doubtful = (distances[segment.first : segment.last] <= shrink).any(axis=1)
        rows = np.flatnonzero(doubtful)
        if not rows.size:
            return np.zeros(0, dtype=int)
        return (rows[:, None] * D + np.arange(1, D)[None, :]).ravel()


class _Reading:
    """One check's state: T_R and the distances at each sample (computed once, in time order,
    as far as the check reads) and the running extremes the verdict reports."""

    def __init__(self, verifier: Verifier, times, q, v, a, deadline: Deadline):
        self.verifier, self.deadline = verifier, deadline
        self.times, self.q, self.v, self.a = times, q, v, a
        count = len(q)
        self.R, self.p = np.empty((count, 3, 3)), np.empty((count, 3))
        self.R1, self.p1 = np.empty((count, 3, 3)), np.empty((count, 3))  # tool 1 in the world
        self.distances = np.full((count, 3), np.inf)  # obstacle, arm, self (KINDS)
        self.done = np.zeros(count, dtype=bool)
        clearance = verifier.clearance
        self.kinds = np.array([bool(clearance.obstacles), True, clearance.checks_self])
        self.worst_position: float | None = None
        self.worst_orientation: float | None = None
        self.worst_limit = 0.0
        self.minima = np.full(3, np.inf)
        # (distances, q) rows whose distances went into the minima: lower bounds (a mesh's
        # hull's, or a bound from the last row measured), made exact in `verdict`.
        self.measured: list[tuple[np.ndarray, np.ndarray]] = []

    def segment(self, index: int, segment: CheckedSegment) -> list[Violation]:
        """Every promise the segment breaks, up to its first collision at a sample."""
        violations = [
            Violation(kind, index, time, detail)
            for time, kind, detail in self.verifier.rate_violations(
                self.times, self.q, self.v, self.a, segment.first, segment.last
            )
        ]
        last = self._read_samples(segment)
        span = np.arange(segment.first, last + 1)
        violations += self._sample_collisions(index, span)
        # Probe points after a sample that already fails need no look.
        horizon = min((x.time for x in violations), default=math.inf)
        if last < segment.last:  # cut short at a collision: the rest of the segment is not read
            segment = CheckedSegment(segment.task, segment.first, last, segment.commanded, False)
        t, Q, interval = quintic_probe(
            self.times, self.q, self.v, self.a, segment.first, segment.last
        )
        on_sample = np.arange(len(t)) % PROBE_DENSITY == 0
        violations += self._position_limits(index, segment, t, Q, on_sample)
        violations += self._probe(index, segment, t, Q, interval, on_sample, t <= horizon)
        violations += self._goal(index, segment)
        self.minima = np.minimum(self.minima, self.distances[span].min(axis=0))
        self.measured.append((self.distances[span], self.q[span]))
        return violations

    def _read_samples(self, segment: CheckedSegment) -> int:
        """T_R and the distances at the segment's samples, a chunk at a time; the last sample
        read (a collision at a sample ends the look: nothing after it is returned)."""
        for chunk in range(segment.first, segment.last + 1, SAMPLE_CHUNK):
            end = min(chunk + SAMPLE_CHUNK, segment.last + 1)
            todo = np.arange(chunk, end)
            todo = todo[~self.done[todo]]
            if todo.size:
                R, p, distances, (R1, p1) = self.verifier._relative(
                    self.q[todo], True, self.deadline
                )
                self.R[todo], self.p[todo], self.distances[todo] = R, p, distances
                self.R1[todo], self.p1[todo] = R1, p1
                self.done[todo] = True
            if (self.distances[chunk:end] < 0.0).any():
                return end - 1
        return segment.last

    def _sample_collisions(self, index: int, span: np.ndarray) -> list[Violation]:
        return self._collisions(index, self.times[span], self.distances[span], self.q[span])

    def _collisions(self, index, t, distances, Q) -> list[Violation]:
        """The first collision of each kind among these points, naming its pair."""
        out = []
        for kind in range(3):
            hit = np.flatnonzero(distances[:, kind] < 0.0)
            if hit.size:
                k = hit[0]
                wc = self.verifier.workcell
                pin.forwardKinematics(wc.model, wc.data, Q[k])
                detail = self.verifier.clearance.collision_detail(kind, distances[k, kind])
                out.append(Violation("collision", index, float(t[k]), detail))
        return out

    def _position_limits(self, index, segment, t, Q, on_sample) -> list[Violation]:
        """Joint position limits at the probe (hard in hqp), widened to where a recovery
        starts outside them."""
        wc = self.verifier.workcell
        lower, upper = wc.lower, wc.upper
        if segment.task < 0:
            start = self.q[segment.first]
            lower, upper = np.minimum(lower, start), np.maximum(upper, start)
        over = np.maximum(Q - upper, lower - Q)
        allowance = np.where(on_sample, LIMIT_ROUNDING, INTERPOLATION_ALLOWANCE)[:, None]
        self.worst_limit = max(self.worst_limit, float(over[::PROBE_DENSITY].max(initial=0.0)))
        if not (self.verifier.hard_position_limits and np.any(over > allowance)):
            return []
        k, j = np.argwhere(over > allowance)[0]
        side = "upper" if Q[k, j] > upper[j] else "lower"
        detail = f"{wc.joint_names[j]} {Q[k, j]:.6g} past its {side} limit by {over[k, j]:.3g}"
        return [Violation("joint_limits", index, float(t[k]), detail)]

    def _probe(self, index, segment, t, Q, interval, on_sample, within) -> list[Violation]:
        """T_R at every probe point (the samples' from above, the points between them by
        forward kinematics) with clearances where the samples' cannot rule a collision out:
        the collisions there, and the distance from the commanded path."""
        commanded = segment.commanded
        path_checked = commanded is not None and not isinstance(commanded, CommandedGoal)
        clear = self.verifier._needs_clearance(self.distances, Q, segment)
        clear = clear[within[clear]]
        between = np.flatnonzero(~on_sample & within)
        need = np.union1d(between, clear) if path_checked else clear
        R, p = np.empty((len(t), 3, 3)), np.empty((len(t), 3))
        R1, p1 = np.empty((len(t), 3, 3)), np.empty((len(t), 3))
        samples = interval[on_sample]
        R[on_sample], p[on_sample] = self.R[samples], self.p[samples]
        R1[on_sample], p1[on_sample] = self.R1[samples], self.p1[samples]
        violations = []
        if need.size:
            R[need], p[need], distances, (R1[need], p1[need]) = self.verifier._relative(
                Q[need], bool(clear.size), self.deadline
            )
            if clear.size:
                in_clear = np.isin(need, clear)
                points = need[in_clear]
                probed = distances[in_clear]
                self.minima = np.minimum(self.minima, probed.min(axis=0, initial=np.inf))
                violations += self._collisions(index, t[points], probed, Q[points])
                self.measured.append((probed, Q[points]))
        if path_checked:
            checked = on_sample | np.isin(np.arange(len(t)), need)
            tool = (R1[checked], p1[checked])
            violations += self._path(index, commanded, t[checked], R[checked], p[checked], tool)
        return violations

    def _path(self, index, commanded, t, R, p, tool) -> list[Violation]:
        tol = self.verifier.tolerance
        position, orientation = commanded.deviation(R, p, tol, self.deadline, tool)
        self.worst_position = max(self.worst_position or 0.0, float(position.max()))
        self.worst_orientation = max(self.worst_orientation or 0.0, float(orientation.max()))
        off = np.flatnonzero((position > tol.position) | (orientation > tol.orientation))
        if not off.size:
            return []
        k = off[0]
        detail = (
            f"{position[k]:.3g} m / {orientation[k]:.3g} rad from the commanded path "
            f"(tolerance {tol.position:g} m / {tol.orientation:g} rad)"
        )
        return [Violation("tracking", index, float(t[k]), detail)]

    def _goal(self, index: int, segment: CheckedSegment) -> list[Violation]:
        """A task's end: a sample at rest, at its goal."""
        if not segment.complete or segment.task < 0:
            return []
        k = segment.last
        assert segment.commanded is not None  # a task's (not the recovery's)
        commanded = segment.commanded
        goal = commanded.end
        position = float(np.linalg.norm(self.p[k] - goal.translation))
        orientation = float(rotation_angles((goal.rotation.T @ self.R[k])[None])[0])
        if isinstance(commanded, CommandedCarry):  # and the object at its last waypoint
            R_object, p_object = commanded.object_poses((self.R1[k : k + 1], self.p1[k : k + 1]))
            end = commanded.object_end
            position = max(position, float(np.linalg.norm(p_object[0] - end.translation)))
            turn = rotation_angles(end.rotation.T @ R_object)
            orientation = max(orientation, float(turn[0]))
        position_tolerance, orientation_tolerance = self.verifier.goal_tolerance
        out = []
        if position > position_tolerance * (1 + 1e-6) or orientation > orientation_tolerance * (
            1 + 1e-6
        ):
            detail = f"ends {position:.3g} m / {orientation:.3g} rad from its goal"
            out.append(Violation("tracking", index, float(self.times[k]), detail))
        if self.verifier.velocity_limit is not None and np.abs(self.v[k]).max() > 0.0:
            out.append(Violation("timing", index, float(self.times[k]), "does not end at rest"))
        return out

    def verdict(self, violation: Violation | None) -> Verdict:
        done = self.done
        relative = [pin.SE3(self.R[k], self.p[k]) if done[k] else None for k in range(len(done))]
        path = None
        if self.worst_position is not None and self.worst_orientation is not None:
            path = (self.worst_position, self.worst_orientation)
        minima = self.minima if done.any() else np.full(3, np.inf)
        if self.verifier.clearance.has_meshes and self.measured:
            minima = self._exact_minima()
        obstacle, arm, own = (float(m) if on else None for m, on in zip(minima, self.kinds))
        assert arm is not None
        return Verdict(violation, path, self.worst_limit, obstacle, arm, own, relative)

    def _exact_minima(self) -> np.ndarray:
        """The least distances on the meshes themselves, kind by kind: the measured rows in
        the order of their lower bounds, each made exact, until the next bound is no lower
        than the best exact distance found (branch and bound: few rows are evaluated)."""
        wc, clearance = self.verifier.workcell, self.verifier.clearance
        bounds = np.concatenate([m[0] for m in self.measured])
        Q = np.concatenate([m[1] for m in self.measured])
        best = np.full(3, np.inf)
        for kind in np.flatnonzero(self.kinds):
            for k in np.argsort(bounds[:, kind]):
                if bounds[k, kind] >= best[kind]:
                    break
                self.deadline.check()
                pin.forwardKinematics(wc.model, wc.data, Q[k])
                value = clearance.least_distance(int(kind))
                best[kind] = min(best[kind], math.inf if value is None else value)
        return best
