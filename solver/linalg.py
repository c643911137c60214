"""Pseudo-inverse and null-space projector from one SVD (paper section 2, ref. [13])."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

DEFAULT_RANK_TOLERANCE = 1e-8  # relative to the largest singular value


@dataclass(frozen=True)
class PseudoInverse:
    pinv: np.ndarray  # J^+ (n x m)
    row_space: np.ndarray  # V_r^T (r x n): orthonormal basis of J's row space
    singular_values: np.ndarray  # descending
    rank: int

    @property
    def projector(self) -> np.ndarray:
        """P_J = I - V_r V_r^T (n x n), onto the null space of J (built when asked)."""
        return np.eye(self.row_space.shape[1]) - self.row_space.T @ self.row_space


def _rank(singular_values: np.ndarray, rank_tolerance: float) -> int:
    if singular_values.size == 0 or singular_values[0] <= 0.0:
        return 0
    return int(np.count_nonzero(singular_values > rank_tolerance * singular_values[0]))


def pseudo_inverse(J: np.ndarray, rank_tolerance: float = DEFAULT_RANK_TOLERANCE) -> PseudoInverse:
    """J^+ and P_J from one economy SVD. Singular values at or below rank_tolerance * s_max
    are treated as zero, so a rank drop (a singular configuration) gives a projector onto
    the larger null space instead of a blow-up."""
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    r = _rank(s, rank_tolerance)
    Vr, Ur = Vt[:r], U[:, :r]
    pinv = (Vr.T / s[:r]) @ Ur.T
    return PseudoInverse(pinv, Vr, s, r)


def damped_pseudo_inverse(
    J: np.ndarray,
    max_damping: float = 0.05,
    singular_region: float = 0.05,
    rank_tolerance: float = DEFAULT_RANK_TOLERANCE,
) -> PseudoInverse:
    """Damped least squares with damping that switches on only near a singularity
    (Nakamura & Hanafusa; Maciejewski & Klein): lambda^2 = (1 - (s_min/eps)^2) lambda_max^2
    when s_min < eps, else 0; J^+ = sum s_i / (s_i^2 + lambda^2) v_i u_i^T. The projector
    stays the exact one of the rank-truncated J (damped J^+ J is not idempotent). One SVD,
    through LAPACK from compiled code (numpy's wrapper costs more than the 6x12 SVD itself)."""
    if J.size == 0:
        return PseudoInverse(
            np.zeros((J.shape[1], J.shape[0])), np.zeros((0, J.shape[1])), np.zeros(0), 0
        )
    pinv, row_space, s, r = _damped_pseudo_inverse(
        np.ascontiguousarray(J, dtype=np.float64), max_damping, singular_region, rank_tolerance
    )
    return PseudoInverse(pinv, row_space, s, r)


@njit(cache=True)
def _damped_pseudo_inverse(J, max_damping, singular_region, rank_tolerance):
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    r = 0
    if s.size and s[0] > 0.0:
        for i in range(s.size):
            if s[i] > rank_tolerance * s[0]:
                r += 1
    # Near a singularity: the smallest singular value of J's rank is small. Directions J
    # has no rank in (more rows than rank, as a composite J_C P_JR always has) are no
    # singularity: they get no gain at all, and no damping.
    s_min = s[r - 1] if r else 0.0
    gains = np.empty(r)
    if s_min >= singular_region:
        for i in range(r):
            gains[i] = 1.0 / s[i]
    else:
        damping2 = (1.0 - (s_min / singular_region) ** 2) * max_damping**2
        for i in range(r):
            gains[i] = s[i] / (s[i] * s[i] + damping2)
    row_space = Vt[:r].copy()
    pinv = (row_space.T * gains) @ np.ascontiguousarray(U[:, :r].T)
    return pinv, row_space, s, r
