"""Relative task sequences -> a joint path, one closed-loop integration step at a time.

Each step builds the task stack (the phase's relative task, then the secondary rows),
asks the resolver for qdot, and scales the whole step so no joint exceeds its velocity
limit (never clamping single joints, so the relative motion keeps its shape); reference
time advances by the same scale.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from . import kernels
from .clearance import Clearance
from .errors import NO_DEADLINE, Deadline, Failure, InfeasibleStep
from .jacobians import KinematicState, relative_distance_jacobian
from .sequence import MoveReference, ScrewReference, error_norms, norm3, pose_error
from .stack import ApproachTask, HardConstraints, MatingTask, StepStack
from .tasks import (
    AbsoluteOrientation,
    AbsolutePose,
    ArmClearance,
    JointLimitAvoidance,
    ObstacleAvoidance,
    Pointing,
    Posture,
    Rows,
)
from .workcell import Workcell


@dataclass(frozen=True)
class ApproachSpec:
    target: pin.SE3
    linear_speed: float
    angular_speed: float
    type: str = "approach"


@dataclass(frozen=True)
class MoveSpec:
    waypoints: tuple[pin.SE3, ...]
    linear_speed: float
    angular_speed: float
    type: str = "move"


@dataclass(frozen=True)
class ScrewSpec:
    axis: np.ndarray
    point: np.ndarray
    pitch: float
    turns: float
    angular_speed: float
    linear_speed: float
    type: str = "screw"


TaskSpec = ApproachSpec | MoveSpec | ScrewSpec


@dataclass
class SecondaryCriteria:
    joint_limits: JointLimitAvoidance | None = None
    obstacles: ObstacleAvoidance | None = None
    arms: ArmClearance | None = None
    absolute: list[AbsolutePose | AbsoluteOrientation | Pointing] = field(default_factory=list)
    posture: Posture | None = None


@dataclass(frozen=True)
class HardLimits:
    """hqp mode's hard inequalities (every level obeys them): joint position limits as
    velocity bounds over the step (with the braking distance the acceleration limit needs),
    velocity limits, acceleration limits between consecutive steps, and velocity dampers
    d_dot >= -xi (d - d_s) / (d_i - d_s) on obstacle and arm distances."""

    acceleration_scale: float = 1.0
    obstacles: bool = False
    arms: bool = False
    arm_safety: float = 0.0  # d_s for the arms: the requested clearance
    obstacle_safety: float = 0.005  # d_s for obstacles, m
    damper_influence: float = 0.1  # d_i - d_s, m
    damper_speed: float = 0.2  # xi, m/s


@dataclass(frozen=True)
class PlannerSettings:
    step: float = 0.01  # integration step, s
    position_gain: float = 10.0  # 1/s, closed loop on the relative pose error
    orientation_gain: float = 10.0
    position_tolerance: float = 1e-4
    orientation_tolerance: float = 1e-3
    velocity_scale: float = 1.0
    stall_time: float = 2.0  # s without progress ends a segment as failed
    # Off the reference by more than this (m, rad) ends a segment as failed: the commanded
    # path's tolerance (the reference sits on the path, so this is the stricter measure).
    max_position_tracking: float = 5e-4
    max_orientation_tracking: float = 1e-3
    max_steps: int = 100_000
    max_joint_step: float = 0.01  # rad (or m) per step: a dense path keeps the timed spline on it
    hard: HardLimits | None = None  # None: no hard limits (pinv); the resolver scales steps instead


@dataclass
class LevelReport:
    name: str
    max_residual: float = 0.0
    final_residual: float = 0.0


@dataclass
class SegmentDiagnostics:
    """hqp mode: what each level was left with, and which hard constraints bound, per segment."""

    levels: dict[str, LevelReport] = field(default_factory=dict)
    active: dict[str, int] = field(default_factory=dict)  # constraint -> steps it was active

    def record(self, residuals: list[tuple[str, float]], active: list[str]) -> None:
        for name, value in residuals:
            report = self.levels.setdefault(name, LevelReport(name))
            report.max_residual = max(report.max_residual, value)
            report.final_residual = value
        for name in active:
            self.active[name] = self.active.get(name, 0) + 1


@dataclass
class SegmentOutcome:
    task: int
    type: str
    start_index: int
    end_index: int
    converged: bool
    final_position_error: float
    final_orientation_error: float
    reference: MoveReference | ScrewReference | None  # None for approach and recovery
    diagnostics: SegmentDiagnostics | None = None


@dataclass
class PathOutcome:
    path: np.ndarray  # (K, N)
    tau: np.ndarray  # (K,) reference time of each point within its segment
    segment_of_point: (
        np.ndarray
    )  # (K,) segment index of each point (a segment's first point is the previous end)
    segments: list[SegmentOutcome]
    failure: Failure | None


class BoundNames:
    """What sets each joint's bound, named only when asked (diagnostics of active bounds):
    the smallest of the velocity, position, braking-distance and acceleration candidates."""

    KINDS = {
        kernels.VELOCITY: "velocity",
        kernels.POSITION: "position",
        kernels.BRAKING: "position",
        kernels.ACCELERATION: "acceleration",
    }

    def __init__(self, joint_names: list[str], kinds: np.ndarray, side: str):
        self.joint_names, self.kinds, self.side = joint_names, kinds, side

    def __getitem__(self, i: int) -> str:
        return f"{self.joint_names[i]} {self.KINDS[int(self.kinds[i])]} {self.side}"

    def __len__(self) -> int:
        return len(self.joint_names)


def _blocking(active: list[str]) -> str:
    """'; blocked by ...' naming the joints held at their position limits, or ''."""
    joints = sorted({name.rsplit(" ", 2)[0] for name in active if " position " in name})
    return f"; blocked by the position limits of {', '.join(joints)}" if joints else ""


class Planner:
    """`resolve(stack)` returns (qdot, diagnostics or None): the pinv chain, or the HQP."""

    def __init__(
        self,
        workcell: Workcell,
        clearance: Clearance,
        criteria: SecondaryCriteria,
        resolve: Callable[[StepStack], tuple[np.ndarray, object]],
        settings: PlannerSettings,
    ):
        self.workcell = workcell
        self.clearance = clearance
        self.criteria = criteria
        self.resolve = resolve
        self.settings = settings
        self.link_joint_ids = [body.joint_id for body in clearance.links]
        # The planner's own speed cap: the limit, and no more than max_joint_step per step.
        self.velocity_limit = np.minimum(
            workcell.velocity_limit * settings.velocity_scale,
            settings.max_joint_step / settings.step,
        )
        hard = settings.hard
        self.acceleration_limit = workcell.acceleration_limit * (
            hard.acceleration_scale if hard else 1.0
        )
        influences = []
        if criteria.obstacles:
            influences.append(criteria.obstacles.influence)
        if criteria.arms:
            influences.append(criteria.arms.clearance + criteria.arms.influence)
        if hard and hard.obstacles:
            influences.append(hard.obstacle_safety + hard.damper_influence)
        if hard and hard.arms:
            influences.append(hard.arm_safety + hard.damper_influence)
        self.proximity_range = max(influences, default=0.0)
        self.qdot = np.zeros(workcell.dof)  # the last step's joint velocity
        self.deadline = NO_DEADLINE
        self._no_rows, self._no_bounds = np.zeros((0, workcell.dof)), np.zeros(0)

    # -- the stack ----------------------------------------------------------------------
    def secondary_rows(self, state: KinematicState, obstacle_hits, arm_hits) -> list[Rows]:
        c = self.criteria
        rows: list[Rows] = []
        if c.joint_limits:
            rows += c.joint_limits.rows(state.q, self.workcell.lower, self.workcell.upper)
        for constraint in c.absolute:
            rows += constraint.rows(state)
        if c.obstacles:
            rows += c.obstacles.rows(state, self.link_joint_ids, obstacle_hits)
        if c.arms:
            rows += c.arms.rows(state, self.link_joint_ids, arm_hits)
        if c.posture:
            rows += c.posture.rows(state.q)
        return rows

    def hard_constraints(
        self, state: KinematicState, h: float, obstacle_hits, arm_hits
    ) -> HardConstraints:
        """Bounds on qdot for a step of h seconds, and the distance dampers."""
        wc, hard = self.workcell, self.settings.hard
        assert hard is not None  # hqp only
        lower, upper, lower_kind, upper_kind = kernels.velocity_bounds(
            state.q, self.qdot, wc.lower, wc.upper, self.velocity_limit, self.acceleration_limit, h
        )
        upper_names = BoundNames(wc.joint_names, upper_kind, "upper")
        lower_names = BoundNames(wc.joint_names, lower_kind, "lower")
        if not (obstacle_hits or arm_hits):
            return HardConstraints(
                lower, upper, lower_names, upper_names, self._no_rows, self._no_bounds, []
            )
        rows, bounds, row_names = [], [], []
        if hard.obstacles:
            for hit in obstacle_hits:
                gap = hit.distance - hard.obstacle_safety
                if gap < hard.damper_influence:
                    # d_dot = -n^T J_a qdot >= -xi gap / d_i
                    rows.append(
                        hit.normal @ state.point_jacobian(self.link_joint_ids[hit.a], hit.point_a)
                    )
                    bounds.append(hard.damper_speed * gap / hard.damper_influence)
                    row_names.append(f"obstacle {hit.b} / link {hit.a}")
        if hard.arms:
            for hit in arm_hits:
                gap = hit.distance - hard.arm_safety
                if gap < hard.damper_influence:
                    J_a = state.point_jacobian(self.link_joint_ids[hit.a], hit.point_a)
                    J_b = state.point_jacobian(self.link_joint_ids[hit.b], hit.point_b)
                    rows.append(-hit.normal @ (J_b - J_a))
                    bounds.append(hard.damper_speed * gap / hard.damper_influence)
                    row_names.append(f"arms {hit.a} / {hit.b}")
        G = np.vstack(rows) if rows else np.zeros((0, wc.dof))
        return HardConstraints(
            lower, upper, lower_names, upper_names, G, np.array(bounds), row_names
        )

    def _time_scale(
        self,
        J_R: np.ndarray,
        feedforward: np.ndarray,
        feedback: np.ndarray,
        hard: HardConstraints,
        h: float,
    ) -> float:
        """The largest s in [0, 1] keeping x = x_prev + J_R^+ (s ff + fb - J_R x_prev) (the
        step closest to the last one that does the task) within the speed bounds (velocity,
        acceleration) and the distance dampers: how fast the reference may advance (the path
        keeps its shape). Position limits are the redundancy's to get around, not a reason
        to slow down."""
        return kernels.time_scale(
            J_R,
            feedforward,
            feedback,
            self.qdot,
            self.velocity_limit,
            self.acceleration_limit,
            h,
            hard.G,
            hard.h,
        )

    # -- planning -----------------------------------------------------------------------
    def plan(
        self, q0: np.ndarray, tasks: Sequence[TaskSpec], deadline: Deadline = NO_DEADLINE
    ) -> PathOutcome:
        self.deadline = deadline
        self._path = [q0.copy()]
        self._tau = [0.0]
        self._segment_of_point = [0]
        self.qdot = np.zeros(self.workcell.dof)
        segments: list[SegmentOutcome] = []
        failure = None
        wc = self.workcell
        if self.settings.hard and (np.any(q0 > wc.upper) or np.any(q0 < wc.lower)):
            outcome, failure = self._recover()
            segments.append(outcome)
        for index, task in enumerate(tasks):
            if failure:
                break
            outcome, failure = self._run_segment(index, task)
            segments.append(outcome)
        return PathOutcome(
            np.array(self._path),
            np.array(self._tau),
            np.array(self._segment_of_point),
            segments,
            failure,
        )

    def _append(self, q: np.ndarray, tau: float, segment: int) -> None:
        self._path.append(q)
        self._tau.append(tau)
        self._segment_of_point.append(segment)

    def _recover(self) -> tuple[SegmentOutcome, Failure | None]:
        """Bring joints that start outside their limits back inside, each at its velocity and
        acceleration limits, before the first task (segment task -1)."""
        wc, s = self.workcell, self.settings
        q = self._path[-1].copy()
        start_index = len(self._path) - 1
        v, a, h = self.velocity_limit, self.acceleration_limit, s.step
        for _ in range(s.max_steps):
            self.deadline.check()
            excess = np.where(q > wc.upper, q - wc.upper, np.where(q < wc.lower, q - wc.lower, 0.0))
            if not excess.any() and not self.qdot.any():
                break
            # Head back at the speed that brakes to rest on the limit; others come to rest.
            wanted = -np.sign(excess) * np.minimum(v, np.sqrt(2 * a * np.abs(excess)))
            self.qdot = np.clip(wanted, self.qdot - a * h, self.qdot + a * h)
            q = q + h * self.qdot
            inside = (q <= wc.upper) & (q >= wc.lower) & (excess != 0.0)
            q = np.where(inside & (np.abs(self.qdot) < a * h), np.clip(q, wc.lower, wc.upper), q)
            self.qdot = np.where(inside & (np.abs(self.qdot) < a * h), 0.0, self.qdot)
            self._append(q.copy(), 0.0, -1)
        outside = [
            n for n, x, lo, hi in zip(wc.joint_names, q, wc.lower, wc.upper) if x > hi or x < lo
        ]
        failure = (
            Failure(
                "joint_limits", -1, f"recovery: {', '.join(outside)} still outside their limits"
            )
            if outside
            else None
        )
        return SegmentOutcome(
            -1, "recovery", start_index, len(self._path) - 1, failure is None, 0.0, 0.0, None
        ), failure

    def _reference(self, task: TaskSpec, start: pin.SE3) -> MoveReference | ScrewReference | None:
        """The reference of a move or screw from where the last task ended (None: approach)."""
        if isinstance(task, MoveSpec):
            return MoveReference(
                start,
                list(task.waypoints),
                task.linear_speed,
                task.angular_speed,
                self.settings.step,
            )
        if isinstance(task, ScrewSpec):
            return ScrewReference(
                start,
                task.axis,
                task.point,
                task.pitch,
                task.turns,
                task.angular_speed,
                task.linear_speed,
            )
        return None

    def _approach_task(
        self,
        task: ApproachSpec,
        goal: pin.SE3,
        error: np.ndarray,
        T_R: pin.SE3,
        J_R: np.ndarray,
        last_rotation: np.ndarray | None,
    ) -> tuple[ApproachTask, np.ndarray]:
        """Eq. 10's rates: distance, rotation and position errors closed at one common rate so
        they finish together. A half turn has two directions: keep the one under way."""
        s = self.settings
        error = error.copy()
        if (
            last_rotation is not None
            and np.linalg.norm(error[3:]) > math.pi - 0.05
            and error[3:] @ last_rotation < 0
        ):
            error[3:] = -error[3:]
        distance = float(np.linalg.norm(T_R.translation))
        target_distance = float(np.linalg.norm(goal.translation))
        d_dot = s.position_gain * (target_distance - distance)
        omega = s.orientation_gain * error[3:]
        linear = s.position_gain * error[:3]
        demand = max(
            abs(d_dot) / task.linear_speed,
            float(np.linalg.norm(linear)) / task.linear_speed,
            float(np.linalg.norm(omega)) / task.angular_speed,
            1.0,
        )
        rates = np.concatenate([[d_dot], omega]) / demand
        return ApproachTask(
            J_R, relative_distance_jacobian(T_R, J_R), rates, linear / demand
        ), error[3:]

    def _run_segment(self, index: int, task: TaskSpec) -> tuple[SegmentOutcome, Failure | None]:
        return _SegmentRun(self, index, task).run()


class _SegmentRun:
    """One task's integration, step by step: the primary task (eq. 9 along a reference, eq.
    10 for an approach), resolved with the self-motion; the state carried between steps."""

    def __init__(self, planner: Planner, index: int, task: TaskSpec):
        s = planner.settings
        self.planner, self.settings, self.index, self.task = planner, s, index, task
        self.q = planner._path[-1].copy()
        self.start_index = len(planner._path) - 1
        start = KinematicState(planner.workcell, self.q).relative_pose.copy()
        self.reference = planner._reference(task, start)
        if self.reference is None:
            assert isinstance(task, ApproachSpec)  # the one task without a reference
            self.goal = task.target
        else:
            self.goal = self.reference.end
        self.label = f"task {index} ({task.type})"
        self.diagnostics = SegmentDiagnostics() if s.hard else None
        self.tau = 0.0
        self.tau_ahead, self.ahead = -1.0, None  # the last reference sample ahead
        self.gains = np.repeat([s.position_gain, s.orientation_gain], 3)
        self.last_rotation: np.ndarray | None = None
        self.best, self.best_step = math.inf, 0
        self.stall_steps = max(int(s.stall_time / s.step), 10)
        self.failure: Failure | None = None
        self.position_error = self.orientation_error = math.inf
        self.goal_error = np.zeros(6)
        self.step = 0
        self.recent_active: list[str] = []
        self.tracking = False

    def run(self) -> tuple[SegmentOutcome, Failure | None]:
        while True:
            self.planner.deadline.check()
            state = KinematicState(self.planner.workcell, self.q)
            self.tracking = self.reference is not None and self.tau < self.reference.duration
            if not self.tracking and self._converged(state.relative_pose):
                break
            time_scale = self._step(state)
            if time_scale is None or self._stopped(state.relative_pose, time_scale):
                break
        return self._outcome()

    def _converged(self, T_R: pin.SE3) -> bool:
        """Converging on the goal: how far it is, and whether that is within the tolerances."""
        self.goal_error = pose_error(self.goal, T_R)
        self.position_error = norm3(self.goal_error[:3])
        self.orientation_error = norm3(self.goal_error[3:])
        s = self.settings
        return (
            self.position_error <= s.position_tolerance
            and self.orientation_error <= s.orientation_tolerance
        )

    def _step(self, state: KinematicState) -> float | None:
        """One integration step; its time scale, or None when the segment fails here."""
        s, planner = self.settings, self.planner
        J_R = state.relative_jacobian()
        # pinv lands each step on the next waypoint (and the end) instead of cutting past
        # it; hqp keeps whole steps (its acceleration bounds scale with the step) and
        # clamps the reference there instead: the time law is at rest at waypoints.
        reference = self.reference if self.tracking else None
        next_break = math.inf if reference is None else reference.next_break(self.tau)
        h = min(s.step, next_break - self.tau) if self.tracking and not s.hard else s.step
        if planner.proximity_range > 0.0:
            obstacle_hits, arm_hits = planner.clearance.evaluate(within=planner.proximity_range)
        else:
            obstacle_hits, arm_hits = [], []
        hard = planner.hard_constraints(state, h, obstacle_hits, arm_hits) if s.hard else None
        primary, time_scale = self._primary(state.relative_pose, J_R, hard, h, next_break)
        if primary is None:
            return None
        stack = StepStack(primary, planner.secondary_rows(state, obstacle_hits, arm_hits), hard)
        resolved = self._resolve(stack)
        if resolved is None:
            return None
        qdot, solution = resolved
        return self._integrate(qdot, solution, hard, h, next_break, time_scale)

    def _primary(self, T_R, J_R, hard, h: float, next_break: float):
        """The step's primary task and its reference's time scale (hqp, under the bounds);
        (None, 1) when the relative path can no longer be followed."""
        s, planner = self.settings, self.planner
        if self.reference is None:
            assert isinstance(self.task, ApproachSpec)
            primary, self.last_rotation = planner._approach_task(
                self.task, self.goal, self.goal_error, T_R, J_R, self.last_rotation
            )
            return primary, 1.0
        # The sample ahead of the last step is this step's target when the step advanced the
        # reference by a whole h (most steps).
        target = self.ahead if self.tau == self.tau_ahead else self.reference.at(self.tau)[0]
        # Feed-forward: the reference's secant over the coming step (exact for the step
        # actually integrated, ramps and turns included).
        self.tau_ahead = min(self.tau + h, next_break)
        self.ahead = self.reference.at(self.tau_ahead)[0]
        feedforward = pose_error(self.ahead, target) / h
        error = pose_error(target, T_R)
        if self.tracking and (
            norm3(error[:3]) > s.max_position_tracking
            or norm3(error[3:]) > s.max_orientation_tracking
        ):
            blocked = _blocking(self.recent_active)
            self.failure = Failure(
                "joint_limits" if blocked else "tracking",
                self.index,
                f"{self.label}: could not follow the relative path (error "
                f"{norm3(error[:3]):.3g} m, {norm3(error[3:]):.3g} rad at t = {self.tau:.2f} s "
                f"of {self.reference.duration:.2f} s){blocked}",
            )
            return None, 1.0
        feedback = self.gains * error
        time_scale = 1.0
        if hard is not None and self.tracking:
            time_scale = planner._time_scale(J_R, feedforward, feedback, hard, h)
        return MatingTask(J_R, time_scale * feedforward + feedback), time_scale

    def _resolve(self, stack: StepStack) -> tuple[np.ndarray, Any] | None:
        """(qdot, the resolver's report); None when no joint velocity is found."""
        try:
            qdot, solution = self.planner.resolve(stack)
        except InfeasibleStep as error:
            detail = f"the hard constraints cannot all hold at t = {self.tau:.2f} s ({error})"
            self.failure = Failure("infeasible", self.index, f"{self.label}: {detail}")
            return None
        if not np.all(np.isfinite(qdot)):
            detail = "the resolver returned a non-finite joint velocity"
            self.failure = Failure("numerical", self.index, f"{self.label}: {detail}")
            return None
        return qdot, solution

    def _integrate(self, qdot, solution, hard, h: float, next_break: float, time_scale: float):
        """q and the reference time advanced; the time scale the step kept."""
        s, planner = self.settings, self.planner
        if hard is None:  # pinv: scale the whole step to the velocity limits
            peak = np.max(np.abs(qdot) / planner.velocity_limit)
            time_scale = 1.0 / peak if peak > 1.0 else 1.0
            advance = min(time_scale * s.step, h)
            self.q = self.q + advance * qdot
            planner.qdot = qdot * (advance / s.step)
        else:
            assert self.diagnostics is not None  # hqp keeps them
            self.diagnostics.record(solution.residuals, solution.active)
            self.recent_active = solution.active
            advance = (
                min(time_scale * h, next_break - self.tau) if self.tracking else time_scale * h
            )
            self.q = self.q + h * qdot
            planner.qdot = qdot
        self.tau += advance
        planner._append(self.q, self.tau, self.index)
        self.step += 1
        return time_scale

    def _stopped(self, T_R: pin.SE3, time_scale: float) -> bool:
        """Progress kept (the reference's while tracking, the goal's after); a stall or the
        step limit ends the segment as a failure."""
        s = self.settings
        progress = self.position_error + 0.1 * self.orientation_error  # 0.1 m per rad
        if self.tracking:  # progress is the reference's: it must keep moving
            self.best = math.inf
            if time_scale > 1e-2:
                self.best_step = self.step
        elif progress < self.best * (1.0 - 1e-3):
            self.best, self.best_step = progress, self.step
        stalled = self.step - self.best_step > self.stall_steps
        too_long = len(self.planner._path) > s.max_steps
        if self.tracking and (stalled or too_long):  # for the reason below
            self.position_error, self.orientation_error = error_norms(self.goal, T_R)
        if stalled:
            self.failure = self._stall()
        elif too_long:
            self.failure = Failure(
                "step_limit",
                self.index,
                f"{self.label}: step limit ({s.max_steps}) reached {self.position_error:.3g} m "
                "from the target",
            )
        return stalled or too_long

    def _stall(self) -> Failure:
        blocked = _blocking(self.recent_active)
        errors = f"{self.position_error:.3g} m / {self.orientation_error:.3g} rad"
        if self.tracking:  # the reference itself could not advance
            assert self.reference is not None
            return Failure(
                "joint_limits" if blocked else "stalled",
                self.index,
                f"{self.label}: stopped at t = {self.tau:.2f} s of its "
                f"{self.reference.duration:.2f} s relative path ({errors} from the final "
                f"waypoint){blocked or '; no joint motion could follow it further'}",
            )
        aim = "target" if self.reference is None else "final waypoint"
        return Failure(
            "joint_limits" if blocked else "unreachable",
            self.index,
            f"{self.label}: stalled {errors} from its {aim}"
            f"{blocked or '; the target may be out of reach'}",
        )

    def _outcome(self) -> tuple[SegmentOutcome, Failure | None]:
        if self.failure and self.tracking:  # stopped on the way: the distance left to the goal
            T_R = KinematicState(self.planner.workcell, self.q).relative_pose
            self.position_error, self.orientation_error = error_norms(self.goal, T_R)
        outcome = SegmentOutcome(
            self.index,
            self.task.type,
            self.start_index,
            len(self.planner._path) - 1,
            self.failure is None,
            self.position_error,
            self.orientation_error,
            self.reference,
            self.diagnostics,
        )
        return outcome, self.failure
