"""Relative task sequences -> a joint path, one closed-loop integration step at a time.

Each step composes (solver/step.py): the state at q, the segment's primary tasks (its
phase: eq. 9 along a reference, or eq. 10's approach) and the secondary tasks, the hard
limits (hqp), and the resolver, which owns its stepping policy. The segment loop only
steps, integrates and tracks progress: converged, stalled, or off the relative path.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .clearance import Clearance
from .errors import NO_DEADLINE, Deadline, Failure, InfeasibleStep
from .jacobians import KinematicState
from .limits import ActiveBound, JointSpeedBounds, Limit, blocked_joints
from .phases import Approach, Carry, Follow
from .sequence import MoveReference, ScrewReference, error_norms, norm3, pose_error
from .step import Nearby, Resolver, Step, StepState, Window
from .tasks import Task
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


@dataclass(frozen=True)
class CarrySpec:
    waypoints: tuple[pin.SE3, ...]  # the object frame's, in the world
    offset: pin.SE3  # the object frame in tool 1's frame
    linear_speed: float
    angular_speed: float
    type: str = "carry"


TaskSpec = ApproachSpec | MoveSpec | ScrewSpec | CarrySpec


@dataclass(frozen=True)
class PlannerSettings:
    step: float = 0.01  # integration step, s
    position_gain: float = 10.0  # 1/s, closed loop on the relative pose error
    orientation_gain: float = 10.0
    position_tolerance: float = 1e-4
    orientation_tolerance: float = 1e-3
    velocity_scale: float = 1.0
    stall_time: float = 2.0  # s without progress ends a segment as failed
    # An approach that closes less than this share of what it commands over stall_time is
    # blocked (a constraint or a lower level holds it): it creeps, and would grind on
    approach_efficiency: float = 0.05
    # Off the reference by more than this (m, rad) ends a segment as failed: the commanded
    # path's tolerance (the reference sits on the path, so this is the stricter measure).
    max_position_tracking: float = 5e-4
    max_orientation_tracking: float = 1e-3
    max_steps: int = 100_000
    max_joint_step: float = 0.01  # rad (or m) per step: a dense path keeps the timed spline on it


def velocity_cap(workcell: Workcell, settings: PlannerSettings) -> np.ndarray:
    """The planner's own speed cap (rad/s or m/s): the limit, and no more than
    max_joint_step per step."""
    return np.minimum(
        workcell.velocity_limit * settings.velocity_scale, settings.max_joint_step / settings.step
    )


@dataclass
class LevelReport:
    name: str
    max_residual: float = 0.0
    final_residual: float = 0.0


@dataclass
class SegmentDiagnostics:
    """hqp mode: what each level was left with, and which hard constraints bound, per segment."""

    levels: dict[str, LevelReport] = field(default_factory=dict)
    active: dict[ActiveBound, int] = field(default_factory=dict)  # -> steps it was active

    def record(self, residuals: list[tuple[str, float]], active: list[ActiveBound]) -> None:
        for name, value in residuals:
            report = self.levels.setdefault(name, LevelReport(name))
            report.max_residual = max(report.max_residual, value)
            report.final_residual = value
        for bound in active:
            self.active[bound] = self.active.get(bound, 0) + 1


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


def _blocking(active: Sequence[ActiveBound]) -> str:
    """'; blocked by ...' naming the joints held at their position limits, or ''."""
    joints = blocked_joints(active)
    return f"; blocked by the position limits of {', '.join(joints)}" if joints else ""


@dataclass(frozen=True)
class Progress:
    """How far a plan has come (the CLI's progress bar; jobs' progress events)."""

    stage: str  # 'planning', then 'timing' (timing and the verifier)
    tasks_done: int
    task_count: int
    steps: int  # integration steps so far


ProgressCallback = Callable[[Progress], None]
PROGRESS_EVERY = 256  # steps between two reports


class Planner:
    """Integrates a task sequence: each segment's primary tasks with the secondary `tasks`
    (any level below the primary), under `limits` (hqp's; none for pinv), by `resolver`."""

    def __init__(
        self,
        workcell: Workcell,
        clearance: Clearance,
        tasks: Sequence[Task],
        limits: Sequence[Limit],
        resolver: Resolver,
        settings: PlannerSettings,
    ):
        self.workcell, self.clearance, self.settings = workcell, clearance, settings
        self.tasks, self.limits, self.resolver = list(tasks), list(limits), resolver
        self.link_joint_ids = [body.joint_id for body in clearance.links]
        # Per kind of pair (obstacle, arm, self), the farthest any task or limit looks.
        unused = (-math.inf,) * 3
        self.proximity_ranges = tuple(
            max(ranges)
            for ranges in zip(
                unused,
                *(getattr(x, "proximity_ranges", unused) for x in [*self.tasks, *self.limits]),
            )
        )
        self.deadline = NO_DEADLINE
        self.progress: ProgressCallback | None = None
        self.step_pause = 0.0
        self._tasks_done, self._task_count = 0, 0

    def state(self, q: np.ndarray, velocity: np.ndarray) -> StepState:
        """The step's state; the pairs nearby are found when a task or limit first asks."""
        nearby = None
        if max(self.proximity_ranges) > -math.inf:

            def nearby() -> Nearby:
                return self.clearance.nearby(q, self.proximity_ranges)

        return StepState(self.workcell, q, velocity, nearby, self.link_joint_ids)

    def step(self, state: StepState, primary: list[Task], window: Window) -> Step:
        """One step: the primary tasks and the secondary ones, under the limits (Pink's
        solve_ik); InfeasibleStep when no joint velocity keeps the hard limits."""
        return self.resolver(state, [*primary, *self.tasks], self.limits, window)

    def plan(
        self,
        q0: np.ndarray,
        tasks: Sequence[TaskSpec],
        deadline: Deadline = NO_DEADLINE,
        progress: ProgressCallback | None = None,
        step_pause: float = 0.0,
    ) -> PathOutcome:
        """step_pause: s slept after each step (tests only: PlanLimits.step_pause)."""
        self.deadline, self.progress, self.step_pause = deadline, progress, step_pause
        self._tasks_done, self._task_count = 0, len(tasks)
        self._path, self._tau, self._segment_of_point = [q0.copy()], [0.0], [0]
        self.velocity = np.zeros(self.workcell.dof)  # the last step's joint velocity
        segments: list[SegmentOutcome] = []
        failure = None
        wc, speed = self.workcell, self._speed_bounds()
        if speed is not None and (np.any(q0 > wc.upper) or np.any(q0 < wc.lower)):
            outcome, failure = self._recover(speed)
            segments.append(outcome)
        for index, task in enumerate(tasks):
            if failure:
                break
            outcome, failure = _Segment(self, index, task).run()
            segments.append(outcome)
            self._tasks_done = index + 1
            self._report()
        return PathOutcome(
            np.array(self._path),
            np.array(self._tau),
            np.array(self._segment_of_point),
            segments,
            failure,
        )

    def _speed_bounds(self) -> JointSpeedBounds | None:
        return next((lim for lim in self.limits if isinstance(lim, JointSpeedBounds)), None)

    def _report(self) -> None:
        if self.progress is not None:
            steps = len(self._path) - 1
            self.progress(Progress("planning", self._tasks_done, self._task_count, steps))

    def _append(self, q: np.ndarray, tau: float, segment: int) -> None:
        self._path.append(q)
        self._tau.append(tau)
        self._segment_of_point.append(segment)
        if self.progress is not None and len(self._path) % PROGRESS_EVERY == 0:
            self._report()

    def _recover(self, speed: JointSpeedBounds) -> tuple[SegmentOutcome, Failure | None]:
        """Bring joints that start outside their limits back inside, each at its velocity and
        acceleration limits, before the first task (segment task -1)."""
        wc = self.workcell
        q = self._path[-1].copy()
        start_index = len(self._path) - 1
        v, a, h = speed.velocity, speed.acceleration, self.settings.step
        qdot = self.velocity
        for _ in range(self.settings.max_steps):
            self.deadline.check()
            excess = np.where(q > wc.upper, q - wc.upper, np.where(q < wc.lower, q - wc.lower, 0.0))
            if not excess.any() and not qdot.any():
                break
            # Head back at the speed that brakes to rest on the limit; others come to rest.
            wanted = -np.sign(excess) * np.minimum(v, np.sqrt(2 * a * np.abs(excess)))
            qdot = np.clip(wanted, qdot - a * h, qdot + a * h)
            q = q + h * qdot
            inside = (q <= wc.upper) & (q >= wc.lower) & (excess != 0.0)
            q = np.where(inside & (np.abs(qdot) < a * h), np.clip(q, wc.lower, wc.upper), q)
            qdot = np.where(inside & (np.abs(qdot) < a * h), 0.0, qdot)
            self._append(q.copy(), 0.0, -1)
        self.velocity = qdot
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

    def phase(self, task: TaskSpec, start: KinematicState) -> Follow | Approach | Carry:
        """The segment's primary: a reference from where the last task ended, an approach,
        or a carry (T_R held where it starts, the object along its world reference)."""
        settings = self.settings
        gains = np.repeat([settings.position_gain, settings.orientation_gain], 3)
        if isinstance(task, CarrySpec):
            carried = start.tool_poses[0] * task.offset
            path = MoveReference(
                carried, list(task.waypoints), task.linear_speed, task.angular_speed, settings.step
            )
            return Carry(start.relative_pose.copy(), task.offset, path, gains)
        relative = start.relative_pose.copy()
        if isinstance(task, ApproachSpec):
            return Approach(
                task.target,
                task.linear_speed,
                task.angular_speed,
                settings.position_gain,
                settings.orientation_gain,
            )
        if isinstance(task, MoveSpec):
            move = MoveReference(
                relative,
                list(task.waypoints),
                task.linear_speed,
                task.angular_speed,
                settings.step,
            )
            return Follow(move, gains)
        screw = ScrewReference(
            relative,
            task.axis,
            task.point,
            task.pitch,
            task.turns,
            task.angular_speed,
            task.linear_speed,
        )
        return Follow(screw, gains)


class _Segment:
    """One task's integration, step by step, and the progress it keeps."""

    def __init__(self, planner: Planner, index: int, task: TaskSpec):
        settings = self.settings = planner.settings
        self.planner, self.index, self.task = planner, index, task
        self.q = planner._path[-1].copy()
        self.start_index = len(planner._path) - 1
        self.phase = planner.phase(task, KinematicState(planner.workcell, self.q))
        self.reference = None if isinstance(self.phase, Approach) else self.phase.reference
        self.label = f"task {index} ({task.type})"
        self.diagnostics = SegmentDiagnostics() if planner.resolver.reports else None
        self.tau = 0.0
        self.best, self.best_step = math.inf, 0
        self.stall_steps = max(int(settings.stall_time / settings.step), 10)
        # the approach's efficiency window: its first step, the progress then, and what the
        # steps since commanded
        self.window_step, self.window_progress, self.window_commanded = 0, math.inf, 0.0
        self.creeping = False
        self.failure: Failure | None = None
        self.position_error = self.orientation_error = math.inf
        self.goal_error = np.zeros(6)
        self.steps = 0
        self.recent_active: list[ActiveBound] = []
        self.tracking = False

    def run(self) -> tuple[SegmentOutcome, Failure | None]:
        planner = self.planner
        while True:
            planner.deadline.check()
            state = planner.state(self.q, planner.velocity)
            window = self.phase.window(self.settings.step, self.tau)
            self.tracking = window.tracking
            if not self.tracking and self._converged(state):
                break
            seconds = planner.resolver.seconds(window)
            primary = self.phase.primary(state, window, seconds, self.goal_error)
            if self.tracking and self._off_path():
                break
            step = self._step(state, primary, window)
            if step is None:
                break
            self._integrate(step)
            if planner.step_pause:
                time.sleep(planner.step_pause)
            if self._stopped(state, step.time_scale):
                break
        return self._outcome()

    def _goal_errors(self, state: StepState) -> None:
        """How far the goal is: T_R's (a carry: the object's, and T_R's drift from its hold,
        whichever is larger)."""
        if isinstance(self.phase, Carry):
            self.goal_error, hold = self.phase.goal_errors(state)
            self.position_error = max(norm3(self.goal_error[:3]), norm3(hold[:3]))
            self.orientation_error = max(norm3(self.goal_error[3:]), norm3(hold[3:]))
            return
        self.goal_error = pose_error(self.phase.goal, state.relative_pose)
        self.position_error = norm3(self.goal_error[:3])
        self.orientation_error = norm3(self.goal_error[3:])

    def _converged(self, state: StepState) -> bool:
        """Converging on the goal: how far it is, and whether that is within the tolerances."""
        self._goal_errors(state)
        settings = self.settings
        return (
            self.position_error <= settings.position_tolerance
            and self.orientation_error <= settings.orientation_tolerance
        )

    def _off_path(self) -> bool:
        """Off the reference by more than the path tolerance: the segment fails here."""
        assert isinstance(self.phase, (Follow, Carry)) and self.reference is not None
        error, settings = self.phase.error, self.settings
        position, orientation = norm3(error[:3]), norm3(error[3:])
        if (
            position <= settings.max_position_tracking
            and orientation <= settings.max_orientation_tracking
        ):
            return False
        blocked = _blocking(self.recent_active)
        self.failure = Failure(
            "joint_limits" if blocked else "tracking",
            self.index,
            f"{self.label}: could not follow the {self._path_name} (error {position:.3g} m, "
            f"{orientation:.3g} rad at t = {self.tau:.2f} s of {self.reference.duration:.2f} s)"
            f"{blocked}",
        )
        return True

    def _step(self, state: StepState, primary: list[Task], window: Window) -> Step | None:
        """The resolver's step; None (and the failure) when it finds no joint velocity."""
        try:
            step = self.planner.step(state, primary, window)
        except InfeasibleStep as error:
            detail = f"the hard constraints cannot all hold at t = {self.tau:.2f} s ({error})"
            self.failure = Failure("infeasible", self.index, f"{self.label}: {detail}")
            return None
        if not math.isfinite(step.qdot @ step.qdot):  # a NaN or inf (or beyond 1e154)
            detail = "the resolver returned a non-finite joint velocity"
            self.failure = Failure("numerical", self.index, f"{self.label}: {detail}")
            return None
        return step

    def _integrate(self, step: Step) -> None:
        planner = self.planner
        if self.diagnostics is not None:
            self.diagnostics.record(step.report.residuals, step.report.active)
            self.recent_active = step.report.active
        self.q = self.q + step.seconds * step.qdot
        planner.velocity = step.qdot * (step.seconds / self.settings.step)
        self.tau += step.progress
        planner._append(self.q, self.tau, self.index)
        self.steps += 1

    @property
    def _path_name(self) -> str:
        return "object's path" if isinstance(self.phase, Carry) else "relative path"

    def _stopped(self, state: StepState, time_scale: float) -> bool:
        """Progress kept (the reference's while tracking, the goal's after); a stall or the
        step limit ends the segment as a failure."""
        progress = self.position_error + 0.1 * self.orientation_error  # 0.1 m per rad
        if self.tracking:  # progress is the reference's: it must keep moving
            self.best = math.inf
            if time_scale > 1e-2:
                self.best_step = self.steps
        elif progress < self.best * (1.0 - 1e-3):
            self.best, self.best_step = progress, self.steps
        stalled = self.steps - self.best_step > self.stall_steps or self._creeping(progress)
        max_steps = self.settings.max_steps
        too_long = len(self.planner._path) > max_steps
        if self.tracking and (stalled or too_long):  # for the reason below
            self._goal_errors(state)
        if stalled:
            self.failure = self._stall()
        elif too_long:
            self.failure = Failure(
                "step_limit",
                self.index,
                f"{self.label}: step limit ({max_steps}) reached {self.position_error:.3g} m "
                "from the target",
            )
        return stalled or too_long

    def _creeping(self, progress: float) -> bool:
        """An approach closing less than approach_efficiency of what it commanded over a
        whole stall window (non-overlapping windows: decided within two)."""
        if not isinstance(self.phase, Approach):
            return False
        self.window_commanded += self.settings.step * self.phase.commanded_progress(
            self.position_error, self.orientation_error
        )
        if self.window_progress == math.inf:
            self.window_progress = progress
        if self.steps - self.window_step < self.stall_steps:
            return False
        closed = self.window_progress - progress
        self.creeping = closed < self.settings.approach_efficiency * self.window_commanded
        self.window_step, self.window_progress, self.window_commanded = self.steps, progress, 0.0
        return self.creeping

    def _stall(self) -> Failure:
        blocked = _blocking(self.recent_active)
        errors = f"{self.position_error:.3g} m / {self.orientation_error:.3g} rad"
        if self.tracking:  # the reference itself could not advance
            assert self.reference is not None
            return Failure(
                "joint_limits" if blocked else "stalled",
                self.index,
                f"{self.label}: stopped at t = {self.tau:.2f} s of its "
                f"{self.reference.duration:.2f} s {self._path_name} ({errors} from the final "
                f"waypoint){blocked or '; no joint motion could follow it further'}",
            )
        aim = "target" if self.reference is None else "final waypoint"
        creeping = (
            f" (closing at under {self.settings.approach_efficiency:.0%} of its commanded rate "
            f"for {self.settings.stall_time:g} s)"
            if self.creeping
            else ""
        )
        return Failure(
            "joint_limits" if blocked else "unreachable",
            self.index,
            f"{self.label}: stalled {errors} from its {aim}{creeping}"
            f"{blocked or '; the target may be out of reach'}",
        )

    def _outcome(self) -> tuple[SegmentOutcome, Failure | None]:
        if self.failure and self.tracking:  # stopped on the way: the distance left to the goal
            T_R = KinematicState(self.planner.workcell, self.q).relative_pose
            self.position_error, self.orientation_error = error_norms(self.phase.goal, T_R)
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
