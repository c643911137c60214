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
    speed: float = 1.0  # the share of the task's speeds the reference ran at (a retry's < 1)


@dataclass
class PathOutcome:
    path: np.ndarray  # (K, N)
    tau: np.ndarray  # (K,) reference time of each point within its segment
    segment_of_point: (
        np.ndarray
    )  # (K,) segment index of each point (a segment's first point is the previous end)
    segments: list[SegmentOutcome]
    failure: Failure | None
    warnings: list[str] = field(default_factory=list)


RETRIED = frozenset({"tracking", "infeasible"})  # failures a slower reference may avoid
MIN_SPEED = 1.0 / 8.0  # the slowest share of a task's speed a retry plans at
AT_LIMIT = 1e-3  # rad (m) from a position limit: a joint counted at it
SINGULAR = 0.05  # J_R's smallest singular value under which an arm counts as stretched
HELD_WITHIN = 0.01  # m beyond a pair's kept clearance: the pair counted as holding it


def _held_pairs(active: Sequence[ActiveBound]) -> list[str]:
    """The body pairs whose distance dampers bound the step (sorted)."""
    return sorted({bound.source for bound in active if bound.kind == "distance"})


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
        self.kept_clearances = tuple(
            max(kept)
            for kept in zip(
                unused,
                *(getattr(x, "kept_clearances", unused) for x in [*self.tasks, *self.limits]),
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
        self.warnings: list[str] = []
        self.velocity = np.zeros(self.workcell.dof)  # the last step's joint velocity
        segments: list[SegmentOutcome] = []
        failure = self._start_collision(q0) or self._beyond_reach(tasks)
        wc, speed = self.workcell, self._speed_bounds()
        outside = np.any(q0 > wc.upper) or np.any(q0 < wc.lower)
        if failure is None and speed is not None and outside:
            outcome, failure = self._recover(speed)
            segments.append(outcome)
        for index, task in enumerate(tasks):
            if failure:
                break
            outcome, failure = self._segment(index, task)
            segments.append(outcome)
            self._tasks_done = index + 1
            self._report()
        return PathOutcome(
            np.array(self._path),
            np.array(self._tau),
            np.array(self._segment_of_point),
            segments,
            failure,
            self.warnings,
        )

    def _segment(self, index: int, task: TaskSpec) -> tuple[SegmentOutcome, Failure | None]:
        """One task; a reference it could not track (or no step could follow) is planned
        again from the task's start at half the speed, while the step budget allows: the
        reference is slowed, not lost. The timed trajectory still runs at the task's own
        speeds wherever the joints allow."""
        mark, velocity = len(self._path), self.velocity.copy()
        speed = 1.0
        while True:
            outcome, failure = _Segment(self, index, task, speed).run()
            slower = speed / 2
            retry = (
                failure is not None
                and failure.kind in RETRIED
                and slower >= MIN_SPEED
                and outcome.reference is not None
                and mark + 2 * outcome.reference.duration / self.settings.step
                < self.settings.max_steps
            )
            if not retry:
                break
            del self._path[mark:], self._tau[mark:], self._segment_of_point[mark:]
            self.velocity = velocity.copy()
            speed = slower
        if speed < 1.0:
            label = f"task {index} ({task.type})"
            held = "held" if failure is None else "still not held"
            self.warnings.append(
                f"{label}: planned at {speed:g} of its speed (at full speed the path could not "
                f"be tracked within the limits; {held} at that speed)"
            )
        return outcome, failure

    def _collision(self, q: np.ndarray) -> str | None:
        """What collides at q (the closest colliding pair), or None."""
        wc = self.workcell
        pin.forwardKinematics(wc.model, wc.data, q)
        for kind, distance in enumerate(self.clearance.collision_distances()):
            if distance is not None and distance < 0.0:
                return self.clearance.collision_detail(kind, distance)
        return None

    def held_pairs(self, q: np.ndarray) -> list[str]:
        """The pairs within HELD_WITHIN of the clearance a task or limit keeps them at, closest
        first (at most three), named with their distances."""
        if max(self.kept_clearances) == -math.inf:
            return []
        wc, clearance = self.workcell, self.clearance
        pin.forwardKinematics(wc.model, wc.data, q)
        within = tuple(kept + HELD_WITHIN for kept in self.kept_clearances)
        nearby = clearance.evaluate(within)
        names = [
            (hit.distance, f"{clearance.links[hit.a].name} – obstacle {hit.b}")
            for hit in nearby.obstacles
        ] + [
            (hit.distance, f"{clearance.links[hit.a].name} – {clearance.links[hit.b].name}")
            for hit in [*nearby.arms, *nearby.selves]
        ]
        return [f"{name} ({distance * 1e3:.0f} mm)" for distance, name in sorted(names)[:3]]

    def _start_collision(self, q0: np.ndarray) -> Failure | None:
        """The start in collision: the plan fails before any task."""
        collision = self._collision(q0)
        if collision is None:
            return None
        return Failure("start_collision", None, f"the start configuration collides: {collision}")

    def _beyond_reach(self, tasks: Sequence[TaskSpec]) -> Failure | None:
        """A target T_R farther than the arms' tools can ever be apart (the bases' distance
        and each arm's reach): the plan fails before any task."""
        reach = self.clearance.tool_separation_bound()
        if reach is None:
            return None
        for index, task in enumerate(tasks):
            poses = (
                [task.target]
                if isinstance(task, ApproachSpec)
                else list(task.waypoints)
                if isinstance(task, MoveSpec)
                else []
            )
            for pose in poses:
                distance = float(np.linalg.norm(pose.translation))
                if distance > reach:
                    return Failure(
                        "unreachable",
                        index,
                        f"task {index} ({task.type}): its target puts the parts {distance:.3g} m "
                        f"apart; the arms can never hold them more than {reach:.3g} m apart",
                        cause="reach",
                    )
        return None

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
        collision = None
        for _ in range(self.settings.max_steps):
            self.deadline.check()
            excess = np.where(q > wc.upper, q - wc.upper, np.where(q < wc.lower, q - wc.lower, 0.0))
            if not excess.any() and not qdot.any():
                break
            # Head back at the speed that brakes to rest on the limit; others come to rest.
            wanted = -np.sign(excess) * np.minimum(v, np.sqrt(2 * a * np.abs(excess)))
            qdot_next = np.clip(wanted, qdot - a * h, qdot + a * h)
            q_next = q + h * qdot_next
            inside = (q_next <= wc.upper) & (q_next >= wc.lower) & (excess != 0.0)
            settle = inside & (np.abs(qdot_next) < a * h)
            q_next = np.where(settle, np.clip(q_next, wc.lower, wc.upper), q_next)
            collision = self._collision(q_next)
            if collision is not None:  # the way back inside is blocked: stop short of it
                qdot = np.zeros_like(qdot)
                break
            q, qdot = q_next, np.where(settle, 0.0, qdot_next)
            self._append(q.copy(), 0.0, -1)
        self.velocity = qdot
        outside = [
            n for n, x, lo, hi in zip(wc.joint_names, q, wc.lower, wc.upper) if x > hi or x < lo
        ]
        blocked = f" (bringing them back would collide: {collision})" if collision else ""
        failure = (
            Failure(
                "start_limits",
                -1,
                f"recovery: {', '.join(outside)} still outside their limits{blocked}",
            )
            if outside
            else None
        )
        return SegmentOutcome(
            -1, "recovery", start_index, len(self._path) - 1, failure is None, 0.0, 0.0, None
        ), failure

    def phase(
        self, task: TaskSpec, start: KinematicState, speed: float = 1.0
    ) -> Follow | Approach | Carry:
        """The segment's primary: a reference from where the last task ended, an approach,
        or a carry (T_R held where it starts, the object along its world reference);
        `speed`: the share of the task's speeds its reference runs at."""
        settings = self.settings
        linear, angular = task.linear_speed * speed, task.angular_speed * speed
        gains = np.repeat([settings.position_gain, settings.orientation_gain], 3)
        if isinstance(task, CarrySpec):
            carried = start.tool_poses[0] * task.offset
            path = MoveReference(carried, list(task.waypoints), linear, angular, settings.step)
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
            move = MoveReference(relative, list(task.waypoints), linear, angular, settings.step)
            return Follow(move, gains)
        screw = ScrewReference(
            relative,
            task.axis,
            task.point,
            task.pitch,
            task.turns,
            angular,
            linear,
        )
        return Follow(screw, gains)


class _Segment:
    """One task's integration, step by step, and the progress it keeps."""

    def __init__(self, planner: Planner, index: int, task: TaskSpec, speed: float = 1.0):
        settings = self.settings = planner.settings
        self.planner, self.index, self.task, self.speed = planner, index, task, speed
        self.q = planner._path[-1].copy()
        self.start_index = len(planner._path) - 1
        self.phase = planner.phase(task, KinematicState(planner.workcell, self.q), speed)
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
            f"{orientation:.3g} rad, {self._along} of the way){blocked}",
        )
        return True

    @property
    def _along(self) -> str:
        """How far along its reference the segment is (a share: the reference's own clock is
        not the returned trajectory's)."""
        duration = self.reference.duration if self.reference is not None else 0.0
        return f"{min(self.tau / duration, 1.0):.0%}" if duration > 0 else "0%"

    def _step(self, state: StepState, primary: list[Task], window: Window) -> Step | None:
        """The resolver's step; None (and the failure) when it finds no joint velocity."""
        try:
            step = self.planner.step(state, primary, window)
        except InfeasibleStep as error:
            where = f"{self._along} of the way" if self.reference is not None else "here"
            detail = f"the hard constraints cannot all hold {where} ({error})"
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
                f"{self.label}: stopped {self._along} of the way along its {self._path_name} "
                f"({errors} from the final waypoint)"
                f"{blocked or '; no joint motion could follow it further'}",
            )
        aim = "target" if self.reference is None else "final waypoint"
        creeping = (
            f" (closing at under {self.settings.approach_efficiency:.0%} of its commanded rate "
            f"for {self.settings.stall_time:g} s)"
            if self.creeping
            else ""
        )
        cause, why = self._unreachable_cause()
        return Failure(
            "unreachable",
            self.index,
            f"{self.label}: stalled {errors} from its {aim}{creeping}{why}",
            cause=cause,
        )

    def _unreachable_cause(self) -> tuple[str | None, str]:
        """Why a goal-seeking segment stopped short: joints at their limits, pairs held at
        their clearance, or J_R losing rank (an arm stretched), in that order."""
        planner, q = self.planner, self.q
        wc = planner.workcell
        joints = blocked_joints(self.recent_active) or [
            name
            for name, x, lo, hi in zip(wc.joint_names, q, wc.lower, wc.upper)
            if x >= hi - AT_LIMIT or x <= lo + AT_LIMIT
        ]
        if joints:
            return "joint_limits", f"; blocked by the position limits of {', '.join(joints)}"
        pairs = _held_pairs(self.recent_active) or planner.held_pairs(q)
        if pairs:
            return "clearance", f"; held by the clearance of {', '.join(pairs)}"
        state = planner.state(q, np.zeros(wc.dof))
        smallest = float(np.linalg.svd(state.relative_jacobian(), compute_uv=False)[-1])
        if smallest < SINGULAR:
            return (
                "singular",
                f"; an arm is stretched: J_R's smallest singular value is {smallest:.2g}",
            )
        return None, "; the target may be out of reach"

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
            self.speed,
        )
        return outcome, self.failure
