"""Hierarchical (lexicographic) QP with hard inequalities, after Kanoun, Lamiraux & Wieber
(2011): level k minimises ||A_k x - b_k||^2 + mu_k ||x||^2 while every higher level keeps the
value it reached, and every level obeys the same hard constraints lb <= x <= ub, G x <= h.
The planner's last level is the Damping task, min ||x||^2 over any freedom left, so the
optimum is unique and every backend lands on the same point.

First the closed form: the levels as equality-constrained least squares (level 1 exactly,
then each level with the rows above held), one small KKT solve each (_qp_kernels). When that
point keeps every hard constraint it is the answer, since an active-set QP with nothing
active stops there. Otherwise one QP per level: proxqp (proxsuite's dense solver, its
iterations bounded, its answer polished to the exact optimum of its active set, DAQP on the
same QP where proxqp stops short or no polish settles) and osqp (through qpsolvers) on the
null-space form (x = x* + Z z, Z an
orthonormal basis of what the solved rows leave free); daqp through its own dense interface
in joint space, the solved rows kept as equality constraints and level 1 tried exactly inside
level 2's QP. DAQP's native hierarchical mode (break_points) is not used: it normalises each
row, so an overdetermined level minimises a row-weighted residual instead of the unweighted
one (docs/choices.md gives the gap), and it has no per-level damping.
"""

from __future__ import annotations

import warnings
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from operator import attrgetter
from typing import Any

import numpy as np
import qpsolvers
import scipy.sparse as sparse
from proxsuite import proxqp

from ..errors import InfeasibleStep
from ..limits import ActiveBound, Constraints, Limit
from ..step import Step, StepState, Window
from ..tasks import (
    LEVEL_DAMPING,
    Damping,
    ObjectPath,
    Priority,
    RelativePose,
    Task,
    level_name,
)
from . import _qp_kernels as kernels

FREEZE_RANK_TOLERANCE = 1e-9
ACTIVE_TOLERANCE = 1e-7  # a hard constraint within this (relative) of its bound is active
POLISH_ACTIVE = (
    1e-6  # a constraint this close (relative) to its bound is taken as active by the polish
)
# A multiplier below this pulls away from its bound: the exact KKT sign. Any slack would keep
# a weakly active bound (multiplier ~ -1e-12) on one solver's answer and drop it on another's,
# and the polished bits would then depend on which solver answered.
POLISH_DUAL = 0.0
POLISH_STEPS = 6
# Bounds on one proxqp solve. Its defaults, 10^4 outer x 1500 inner iterations, let one
# ill-conditioned step (a schemathesis case: a 7-joint DH arm with 1e-300 lengths and 505 m
# links) sit 6.7 s per solve inside a C call no deadline reaches; a well-posed step takes
# under 20 outer iterations of one inner each (the examples).
PROXQP_MAX_ITERATIONS = 100
PROXQP_MAX_INNER_ITERATIONS = 20
DAQP_INFINITY = 1e30  # DAQP's "no bound"
REGULARISATION = 1e-6  # mu: each level minimises ||A x - b||^2 + mu ||x||^2 (positive definite)


def _proxqp(
    P: np.ndarray, q: np.ndarray, G: np.ndarray, h: np.ndarray, eps_abs: float
) -> np.ndarray | None:
    """min 1/2 z'Pz + q'z s.t. G z <= h with proxqp's dense solver, its iterations bounded
    (qpsolvers' proxqp call, like proxsuite's functional one, cannot bound the inner ones)."""
    qp = proxqp.dense.QP(q.size, 0, h.size)
    qp.settings.eps_abs, qp.settings.eps_rel = eps_abs, 0.0
    qp.settings.max_iter, qp.settings.max_iter_in = (
        PROXQP_MAX_ITERATIONS,
        PROXQP_MAX_INNER_ITERATIONS,
    )
    qp.settings.verbose = False
    qp.init(P, q, None, None, G, np.full(h.size, -np.inf), h)
    qp.solve()
    return (
        qp.results.x.copy()
        if qp.results.info.status == proxqp.QPSolverOutput.PROXQP_SOLVED
        else None
    )


def _polished(
    P: np.ndarray, q: np.ndarray, G: np.ndarray, h: np.ndarray, z: np.ndarray
) -> np.ndarray | None:
    """The exact optimum on the active set an iterative solver's answer z reveals (OSQP's
    polish), corrected by a few active-set steps where that set was off: one KKT solve
    each, kept once primal and dual feasible. proxqp's answers carry rounding that depends
    on the heap's layout (the same QP differs from one request to the next in the last
    bits); the polished point is the same every time. None when no set settles (a
    degenerate vertex: more active rows than joints, or dependent ones)."""
    scale = 1.0 + np.abs(h)
    active = (h - G @ z) <= POLISH_ACTIVE * scale
    n = q.size
    for _ in range(POLISH_STEPS):
        A = G[active]
        m = A.shape[0]
        if m > n:
            return None
        K = np.zeros((n + m, n + m))
        K[:n, :n], K[:n, n:], K[n:, :n] = P, A.T, A
        try:
            solution = np.linalg.solve(K, np.concatenate([-q, h[active]]))
        except np.linalg.LinAlgError:
            return None
        x, multipliers = solution[:n], solution[n:]
        violation = (G @ x - h) / scale
        if violation.max(initial=-np.inf) > 1e-9:  # a bound the set missed: add the worst
            active[int(np.argmax(violation))] = True
        elif multipliers.size and multipliers.min() < POLISH_DUAL:  # one that pulls: drop it
            active[np.flatnonzero(active)[int(np.argmin(multipliers))]] = False
        else:
            return x
    return None


@dataclass(slots=True)
class Objective:
    """One level's least squares: min ||A x - b||^2 + damping ||x||^2."""

    name: str
    A: np.ndarray  # m x N
    b: np.ndarray  # m
    damping: float = REGULARISATION


@dataclass
class Hierarchy:
    """The levels, highest priority first, their rows stacked in one matrix: level k is
    rows starts[k]:starts[k + 1] of A and b, damped by damping[k]. The first `reported`
    levels are the tasks' (a damping level's residual is |x| itself, not a shortfall)."""

    names: list[str]
    A: np.ndarray
    b: np.ndarray
    starts: np.ndarray
    damping: np.ndarray
    reported: int

    @cached_property
    def levels(self) -> list[Objective]:
        starts = self.starts
        return [
            Objective(
                name,
                self.A[starts[k] : starts[k + 1]],
                self.b[starts[k] : starts[k + 1]],
                float(self.damping[k]),
            )
            for k, name in enumerate(self.names)
        ]

    @classmethod
    def of(cls, levels: Sequence[Objective]) -> Hierarchy:
        levels = [lv for lv in levels if lv.A.shape[0]]
        starts = np.cumsum([0] + [lv.A.shape[0] for lv in levels])
        return cls(
            [lv.name for lv in levels],
            np.concatenate([lv.A for lv in levels]),
            np.concatenate([lv.b for lv in levels]),
            starts,
            np.array([lv.damping for lv in levels]),
            len(levels),  # levels given by hand: every one reported
        )

    @classmethod
    def of_tasks(cls, state: StepState, tasks: Sequence[Task]) -> Hierarchy:
        """The tasks' rows grouped by level (tasks of one level in their given order); a
        level whose tasks ask nothing is left out."""
        blocks, rates, shape = [], [], []
        for task in sorted(tasks, key=_level):
            rows = task.rows(state)
            if rows is None:
                continue
            blocks.append(rows[0])
            rates.append(rows[1])
            shape.append((task.level, task.name, rows[0].shape[0]))
        names, starts, damping, reported = _layout(tuple(shape))
        return cls(names, np.concatenate(blocks), np.concatenate(rates), starts, damping, reported)


_LAYOUTS: dict[tuple, tuple[list[str], np.ndarray, np.ndarray, int]] = {}


def _layout(shape: tuple) -> tuple[list[str], np.ndarray, np.ndarray, int]:
    """A hierarchy's level names, row starts, damping and reported count from its tasks'
    (level, name, rows), in level order; the same shape recurs step after step (kept, up to
    a bounded number of shapes; the arrays are read only)."""
    layout = _LAYOUTS.get(shape)
    if layout is not None:
        return layout
    names: list[str] = []
    starts, damping = [0], []
    current = -1
    for level, name, count in shape:
        if level != current:
            current = level
            names.append(level_name(level, name))
            starts.append(starts[-1])
            damping.append(LEVEL_DAMPING[level])
        starts[-1] += count
    reported = len(names) - (current == _DAMPING)
    layout = (names, np.array(starts), np.array(damping), reported)
    if len(_LAYOUTS) >= 4096:
        _LAYOUTS.clear()
    _LAYOUTS[shape] = layout
    return layout


_level = attrgetter("level")
_DAMPING = int(Priority.DAMPING)


@dataclass(slots=True)
class Solution:
    x: np.ndarray
    residuals: list[tuple[str, float]]  # per reported level: ||A_k x - b_k||
    active: list[ActiveBound]  # hard constraints at their bound, levels given up


class HierarchicalQP:
    """Solve a hierarchy of levels under hard constraints. `solver` is proxqp, osqp or daqp."""

    def __init__(self, solver: str = "proxqp", tolerance: float = 1e-7, shortcut: bool = True):
        self.solver = solver
        self.shortcut = shortcut  # try the closed form first
        self.tolerance = tolerance
        self.failed_levels: list[str] = []
        self.counts: Counter[str] = Counter()  # steps answered by the closed form and by the QPs
        if solver in ("daqp", "proxqp"):  # proxqp's answers that no polish settles go to DAQP
            import daqp

            self._daqp_solve = daqp.solve

    def solve(self, hierarchy: Hierarchy | Sequence[Objective], hard: Constraints) -> Solution:
        if not isinstance(hierarchy, Hierarchy):
            hierarchy = Hierarchy.of(hierarchy)
        self.failed_levels = []
        x = self._equality_hierarchy(hierarchy, hard) if self.shortcut and hierarchy.names else None
        if x is None:
            self.counts["QPs"] += 1
            levels = hierarchy.levels
            x = (
                self._solve_daqp(levels, hard)
                if self.solver == "daqp"
                else self._solve_sequential(levels, hard)
            )
        else:
            self.counts["closed form"] += 1
        # Solver noise within tolerance: keep the bounds exact.
        x, at_upper, at_lower, norms = kernels.finish(
            x, hard.lower, hard.upper, hierarchy.A, hierarchy.b, hierarchy.starts, ACTIVE_TOLERANCE
        )
        reported = hierarchy.reported
        residuals = list(zip(hierarchy.names[:reported], norms[:reported].tolist()))
        active = hard.active(x, at_upper, at_lower, ACTIVE_TOLERANCE)
        return Solution(
            x, residuals, active + [ActiveBound(name, "gave_up") for name in self.failed_levels]
        )

    # -- no hard constraint active: the closed form ------------------------------------
    def _equality_hierarchy(self, hierarchy: Hierarchy, hard: Constraints) -> np.ndarray | None:
        """The levels as equality-constrained least squares, one KKT solve each
        (kernels.equality_hierarchy); the answer when it keeps every hard constraint, since
        an active-set QP with nothing active lands on that very point. None otherwise."""
        try:
            x, ok = kernels.equality_hierarchy(
                hierarchy.A,
                hierarchy.b,
                hierarchy.starts,
                hierarchy.damping,
                hard.lower,
                hard.upper,
                hard.G,
                hard.h,
                self.tolerance,
            )
        except np.linalg.LinAlgError:  # singular rows: the QPs handle them
            return None
        return x if ok else None

    # -- one QP per level ---------------------------------------------------------------
    def _solve_daqp(self, levels: list[Objective], hard: Constraints) -> np.ndarray:
        """The same levels in joint space, one DAQP call per level: the rows solved so far are
        equality constraints at the values they reached (DAQP keeps equalities active) and the
        hard bounds are its simple bounds. Level 1 is first tried exactly, as equalities of
        level 2's QP: when the primary is feasible within the hard constraints (most steps),
        that is its lexicographic optimum and one QP is saved; otherwise level 1 is solved as
        a least squares of its own. Stops once the frozen rows fix every joint."""
        n = hard.lower.size
        pending = list(levels)
        x = np.zeros(n)
        frozen_A, frozen_b = np.zeros((0, n)), np.zeros(0)
        if len(pending) > 1:
            primary, following = pending[0], pending[1]
            solution = self._daqp_level(following, primary.A, primary.b, hard)
            if solution is not None:
                x = solution
                pending = pending[2:]
                if not pending or primary.A.shape[0] + following.A.shape[0] >= n:
                    return x
                frozen_A = np.vstack([primary.A, following.A])
                frozen_b = np.concatenate([primary.b, following.A @ x])
        for k, level in enumerate(pending):
            if frozen_A.shape[0] >= n:
                break
            solution = self._daqp_level(level, frozen_A, frozen_b, hard)
            if solution is not None:
                x = solution
            else:  # the level gives way; x (feasible) stays
                self.failed_levels.append(level.name)
            if k + 1 < len(pending) and frozen_A.shape[0] + level.A.shape[0] < n:
                frozen_A = np.vstack([frozen_A, level.A])
                frozen_b = np.concatenate([frozen_b, level.A @ x])
            else:  # nothing below can move: the rows fix every joint, or no level is left
                break
        return x

    def _daqp_level(
        self, level: Objective, equal_A: np.ndarray, equal_b: np.ndarray, hard: Constraints
    ) -> np.ndarray | None:
        """min ||A x - b||^2 + mu ||x||^2 s.t. equal_A x = equal_b and the hard constraints
        (the damping level: min ||x||^2); None when DAQP finds it infeasible."""
        H, f, M, upper, lower, sense = kernels.level_qp(
            level.A,
            level.b,
            level.damping,
            equal_A,
            equal_b,
            hard.lower,
            hard.upper,
            hard.G,
            hard.h,
        )
        solution, _, flag, _ = self._daqp_solve(
            H, f, M, upper, lower, sense, primal_tol=self.tolerance, eps_prox=0.0
        )
        return np.asarray(solution) if flag >= 0 else None

    def _qp(self, P, q, C, c_low, c_high) -> np.ndarray:
        """min 1/2 z'Pz + q'z s.t. c_low <= C z <= c_high: on proxqp, or through qpsolvers on
        osqp."""
        finite = np.isfinite(c_low)
        G = np.vstack([C, -C[finite]])
        h = np.concatenate([c_high, -c_low[finite]])
        if self.solver == "proxqp":
            return self._proxqp_polished(P, q, G, h, C, c_low, c_high)
        options: dict[str, Any] = {"eps_abs": self.tolerance, "eps_rel": 0.0}
        if self.solver == "osqp":
            # osqp wants CSC; build it once here rather than letting qpsolvers convert.
            P, G = sparse.csc_matrix(P), sparse.csc_matrix(G)
            options.update(max_iter=20000, eps_rel=self.tolerance)

        # An ADMM solver can misjudge a tight degenerate QP: loosen, retry.
        for _attempt in range(3):
            with warnings.catch_warnings():
                # osqp 1.x announces a future default on every solve.
                warnings.simplefilter("ignore", PendingDeprecationWarning)
                z = qpsolvers.solve_qp(P, q, G, h, solver=self.solver, **options)
            if z is not None:
                return z
            options["eps_abs"] *= 10.0
        raise InfeasibleStep(f"{self.solver} found no solution")

    def _proxqp_polished(self, P, q, G, h, C, c_low, c_high) -> np.ndarray:
        """proxqp's answer polished to the exact optimum of its active set. Where proxqp stops
        short (its iterations are bounded) or no polish settles, DAQP (an exact active-set
        solver) answers the same QP, and its answer is polished too: the level's optimum
        either way, the same bits for the same request. proxqp's own last bits, and even
        whether it converges within its iterations, follow the heap's layout; DAQP's
        factorisation rounds differently from the polish's KKT solve (1e-12 apart), so an
        unpolished DAQP answer would make the bits depend on what the process did before."""
        z = _proxqp(P, q, G, h, self.tolerance)
        x = None if z is None else _polished(P, q, G, h, z)
        if x is not None:
            return x
        self.counts["DAQP after proxqp"] += 1
        sense = np.zeros(c_high.size, np.int32)
        lower = np.where(np.isfinite(c_low), c_low, -DAQP_INFINITY)
        solution, _, flag, _ = self._daqp_solve(
            P, q, C, c_high, lower, sense, primal_tol=self.tolerance, eps_prox=0.0
        )
        if flag < 0:
            raise InfeasibleStep(f"proxqp and DAQP found no solution (DAQP exit flag {flag})")
        z = np.asarray(solution)
        x = _polished(P, q, G, h, z)
        return z if x is None else x

    def _feasible_start(self, hard: Constraints) -> np.ndarray:
        """The joint velocity closest to rest within the hard constraints (the box, then
        G x <= h). A moving arm's acceleration bounds can exclude rest: levels started there
        would meet the box only at the final clip, which breaks rows the QPs kept (a distance
        damper, the primary). Where no point keeps them all, the box is kept and the rows
        rest violates are held where they are (no level makes them worse)."""
        x = np.clip(np.zeros(hard.lower.size), hard.lower, hard.upper)
        if not hard.G.size or np.all(hard.G @ x <= hard.h):
            return x
        n = x.size
        C = np.vstack([np.eye(n), hard.G])
        c_low = np.concatenate([hard.lower, np.full(hard.h.size, -np.inf)])
        c_high = np.concatenate([hard.upper, hard.h])
        try:
            z = self._qp(np.eye(n), np.zeros(n), C, c_low, c_high)
        except InfeasibleStep:
            return x
        return np.clip(z, hard.lower, hard.upper)

    def _solve_sequential(self, levels: list[Objective], hard: Constraints) -> np.ndarray:
        """Level by level on the remaining freedom x = x* + Z z, Z an orthonormal basis of the
        null space of every row solved so far: higher levels keep their values exactly and
        each QP starts from a feasible point (z = 0): the first from _feasible_start."""
        n = hard.lower.size
        x = self._feasible_start(hard)
        Z = np.eye(n)
        solved_rows = np.zeros((0, n))
        for level in levels:
            AZ = level.A @ Z
            P = AZ.T @ AZ + level.damping * np.eye(Z.shape[1])
            q = -AZ.T @ (level.b - level.A @ x) + level.damping * (Z.T @ x)
            C = np.vstack([Z, hard.G @ Z]) if hard.G.size else Z
            c_high = (
                np.concatenate([hard.upper - x, hard.h - hard.G @ x])
                if hard.G.size
                else hard.upper - x
            )
            c_low = (
                np.concatenate([hard.lower - x, np.full(hard.h.size, -np.inf)])
                if hard.G.size
                else hard.lower - x
            )
            try:
                # A margin of ten solver tolerances keeps z = 0 strictly inside, so no
                # backend mistakes a tight bound for infeasibility; the final clip keeps
                # the bounds exact.
                margin = 10 * self.tolerance
                x = x + Z @ self._qp(
                    P, q, C, np.minimum(c_low, 0.0) - margin, np.maximum(c_high, 0.0) + margin
                )
            except InfeasibleStep:
                # z = 0 is feasible by construction: a solver that gives up on a degenerate
                # level leaves it where the levels above put it (reported as its residual).
                self.failed_levels.append(level.name)
            solved_rows = np.vstack([solved_rows, level.A])
            _, sv, Vt = np.linalg.svd(solved_rows, full_matrices=True)
            rank = (
                int(np.count_nonzero(sv > FREEZE_RANK_TOLERANCE * max(sv[0], 1.0)))
                if sv.size
                else 0
            )
            if rank >= n:
                break
            Z = Vt[rank:].T
        return x


class HQPResolver:
    """hqp's stepping policy: whole steps (its acceleration bounds scale with the step), the
    reference slowed (time scale s in [0, 1]) so the relative path keeps its shape under the
    speed bounds and dampers, and the levels solved lexicographically under every limit."""

    reports = True

    def __init__(self, solver: str, step: float):
        self.qp = HierarchicalQP(solver)
        self.step = step

    def seconds(self, window: Window) -> float:
        return self.step

    def __call__(
        self, state: StepState, tasks: Sequence[Task], limits: Sequence[Limit], window: Window
    ) -> Step:
        dt = self.step
        hard = Constraints.of([limit.constraint(state, dt) for limit in limits])
        primary, time_scale = tasks[0], 1.0
        if isinstance(primary, RelativePose) and _primary_and_damping(tasks):
            step = self._primary_closed_form(state, primary, hard, window)
            if step is not None:
                return step
        if isinstance(primary, RelativePose) and primary.tracking:
            time_scale = primary.time_scale = _time_scale(
                state, state.relative_jacobian(), primary.feedforward, primary.feedback, hard, dt
            )
        carried = tasks[1] if len(tasks) > 1 and isinstance(tasks[1], ObjectPath) else None
        if carried is not None and carried.tracking and isinstance(primary, RelativePose):
            J_object, _ = carried.rows(state)
            time_scale = carried.time_scale = _time_scale(
                state,
                np.vstack([state.relative_jacobian(), J_object]),
                np.concatenate([np.zeros(6), carried.feedforward]),
                np.concatenate([primary.feedback, carried.feedback]),
                hard,
                dt,
            )
        solution = self.qp.solve(Hierarchy.of_tasks(state, tasks), hard)
        return Step(solution.x, dt, min(time_scale * dt, window.to_break), time_scale, solution)

    def _primary_closed_form(
        self, state: StepState, primary: RelativePose, hard: Constraints, window: Window
    ) -> Step | None:
        """The default request's hierarchy (eq. 9's primary, then damping) under joint bounds
        alone: time scale, closed form and finish in one compiled call; the same point as the
        general path (kernels.primary_closed_form). None when the QPs must decide."""
        joints = hard.joints
        if joints is None or hard.h.size or not self.qp.shortcut:
            return None
        dt = self.step
        try:
            time_scale, ok, x, at_upper, at_lower, residual = kernels.primary_closed_form(
                state.relative_jacobian(),
                primary.feedforward,
                primary.feedback,
                primary.tracking,
                state.velocity,
                joints.velocity,
                joints.acceleration,
                dt,
                hard.lower,
                hard.upper,
                self.qp.tolerance,
                ACTIVE_TOLERANCE,
            )
        except np.linalg.LinAlgError:  # singular rows: the general path
            return None
        if primary.tracking:
            primary.time_scale = time_scale
        if not ok:
            return None
        self.qp.counts["closed form"] += 1
        solution = Solution(
            x,
            [(primary.name, residual)],
            hard.active(x, at_upper, at_lower, ACTIVE_TOLERANCE),
        )
        return Step(x, dt, min(time_scale * dt, window.to_break), time_scale, solution)


def _primary_and_damping(tasks: Sequence[Task]) -> bool:
    """The hierarchy is eq. 9's primary and the damping level, nothing between."""
    return len(tasks) == 2 and type(tasks[1]) is Damping


def _time_scale(
    state: StepState,
    J: np.ndarray,
    feedforward: np.ndarray,
    feedback: np.ndarray,
    hard: Constraints,
    dt: float,
) -> float:
    """The largest s in [0, 1] keeping x = x_prev + J^+ (s ff + fb - J x_prev) (the step
    closest to the last one that does the task) within the speed bounds (velocity,
    acceleration) and the distance dampers: how fast the reference may advance (the path
    keeps its shape). J is J_R (a move, a screw) or, for a carry, [J_R; J_O] with no
    feed-forward on the hold. Position limits are the redundancy's to get around, not a
    reason to slow down."""
    joints = hard.joints
    assert joints is not None  # the planner's limits always bound the joints
    return kernels.time_scale(
        J,
        feedforward,
        feedback,
        state.velocity,
        joints.velocity,
        joints.acceleration,
        dt,
        hard.G,
        hard.h,
    )
