"""Hierarchical (lexicographic) QP with hard inequalities, after Kanoun, Lamiraux & Wieber
(2011): level k minimises its residual ||A_k x - b_k||^2 while every higher level keeps the
optimum it reached, and every level obeys the same hard constraints
lb <= x <= ub, G x <= h.

One QP per level; a solved level's task values are frozen as equalities Q^T x = Q^T x* on an
orthonormal basis Q of all rows so far (dependent rows across levels stay well posed). The
last level is damping, min ||x||^2, which makes the optimum unique, so every backend lands on
the same point: proxqp and osqp through qpsolvers, daqp through its own dense interface
(cheaper than qpsolvers' conversions in this loop). DAQP's native hierarchical mode
(break_points) was tried and left out: on a 3-level test it stopped 0.12 away from the
lexicographic optimum that the sequential levels and the null-space hierarchy agree on.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import qpsolvers
import scipy.sparse as sparse

FREEZE_RANK_TOLERANCE = 1e-9
REGULARISATION = 1e-10  # keeps each level's Hessian positive definite


@dataclass
class Level:
    name: str
    A: np.ndarray  # m x N
    b: np.ndarray  # m


@dataclass
class HardConstraints:
    lower: np.ndarray  # N
    upper: np.ndarray  # N
    bound_names: list[str]
    G: np.ndarray  # k x N, G x <= h
    h: np.ndarray
    row_names: list[str] = field(default_factory=list)


@dataclass
class Solution:
    x: np.ndarray
    residuals: list[tuple[str, float]]  # per level: ||A_k x - b_k||
    active: list[str]  # hard constraints at their bound


class InfeasibleStep(RuntimeError):
    pass


def _active(hard: HardConstraints, x: np.ndarray, tolerance: float = 1e-7) -> list[str]:
    names = [n for n, lo, hi, v in zip(hard.bound_names, hard.lower, hard.upper, x)
             if v >= hi - tolerance * max(1.0, abs(hi)) or v <= lo + tolerance * max(1.0, abs(lo))]
    if hard.G.size:
        slack = hard.h - hard.G @ x
        names += [n for n, s, limit in zip(hard.row_names, slack, hard.h) if s <= tolerance * max(1.0, abs(limit))]
    return names


class HierarchicalQP:
    """Solve a list of levels under hard constraints. `solver` is proxqp, osqp or daqp;
    daqp uses its native hierarchical mode."""

    def __init__(self, solver: str = "proxqp", tolerance: float = 1e-9):
        self.solver = solver
        self.tolerance = tolerance
        if solver == "daqp":
            import daqp

            self._daqp_solve = daqp.solve

    def solve(self, levels: list[Level], hard: HardConstraints) -> Solution:
        levels = [lv for lv in levels if lv.A.shape[0]]
        x = self._solve_sequential(levels, hard)
        residuals = [(lv.name, float(np.linalg.norm(lv.A @ x - lv.b))) for lv in levels]
        return Solution(x, residuals, _active(hard, x))

    # -- one QP per level ---------------------------------------------------------------
    def _daqp(self, P, q, G, h, A, b, lower, upper) -> np.ndarray:
        """DAQP's dense interface directly: simple bounds first, then G rows, then equalities."""
        n = q.size
        rows = [M for M in (G, A) if M is not None]
        M = np.vstack(rows) if rows else np.zeros((0, n))
        upper_all = np.concatenate([upper] + ([h] if G is not None else []) + ([b] if A is not None else []))
        lower_all = np.concatenate([lower] + ([np.full(h.size, -1e30)] if G is not None else []) + ([b] if A is not None else []))
        sense = np.zeros(upper_all.size, dtype=np.int32)
        if A is not None:
            sense[upper_all.size - b.size:] = 5
        x, _, flag, _ = self._daqp_solve(P, q, np.ascontiguousarray(M), upper_all, lower_all, sense,
                                         primal_tol=self.tolerance, eps_prox=0.0)
        if flag < 0:
            raise InfeasibleStep(f"daqp exit flag {flag}")
        return np.asarray(x)

    def _qp(self, P, q, G, h, A, b, lower, upper) -> np.ndarray:
        if self.solver == "daqp":
            return self._daqp(P, q, G, h, A, b, lower, upper)
        options = {"eps_abs": self.tolerance, "eps_rel": 0.0}
        if self.solver == "osqp":
            # osqp wants CSC; build it once here rather than letting qpsolvers convert.
            P, G = sparse.csc_matrix(P), sparse.csc_matrix(G) if G is not None else None
            A = sparse.csc_matrix(A) if A is not None else None
            options.update(polishing=True, max_iter=20000, eps_rel=self.tolerance)
        x = qpsolvers.solve_qp(P, q, G, h, A, b, lower, upper, solver=self.solver, **options)
        if x is None:
            raise InfeasibleStep(f"{self.solver} found no solution")
        return x

    def _solve_sequential(self, levels: list[Level], hard: HardConstraints) -> np.ndarray:
        n = hard.lower.size
        G = hard.G if hard.G.size else None
        h = hard.h if hard.G.size else None
        frozen_rows = np.zeros((0, n))
        x = np.zeros(n)
        for level in levels + [Level("damping", np.eye(n), np.zeros(n))]:
            P = level.A.T @ level.A + REGULARISATION * np.eye(n)
            q = -level.A.T @ level.b
            if frozen_rows.shape[0]:
                A_eq, b_eq = frozen_rows, frozen_rows @ x
            else:
                A_eq = b_eq = None
            x = self._qp(P, q, G, h, A_eq, b_eq, hard.lower, hard.upper)
            # Freeze this level's achieved values on an orthonormal basis of all rows so far.
            stacked = np.vstack([frozen_rows, level.A])
            _, s, Vt = np.linalg.svd(stacked, full_matrices=False)
            rank = int(np.count_nonzero(s > FREEZE_RANK_TOLERANCE * max(s[0], 1.0))) if s.size else 0
            frozen_rows = Vt[:rank]
            if rank == n:
                break
        return x
