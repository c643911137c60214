"""Pseudo-inverse and null-space projector from one factorisation (paper section 2, ref. [13])."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

DEFAULT_RANK_TOLERANCE = 1e-8  # relative to the largest singular value


@dataclass(frozen=True)
class PseudoInverse:
    pinv: np.ndarray  # J^+ (n x m)
    row_space: np.ndarray  # V_r^T (r x n): orthonormal basis of J's row space
    rank: int
    null_basis: np.ndarray | None = None  # N (n x (n - r)), orthonormal, when it was asked for

    @property
    def null_space(self) -> np.ndarray:
        """N (n x (n - r)): an orthonormal basis of J's null space, P_J = N N^T."""
        if self.null_basis is None:
            raise ValueError("the null-space basis was not computed (ask with null_space=True)")
        return self.null_basis

    @property
    def projector(self) -> np.ndarray:
        """P_J = I - V_r^T V_r (n x n), onto the null space of J (built when asked)."""
        return np.eye(self.row_space.shape[1]) - self.row_space.T @ self.row_space

    def project(self, x: np.ndarray) -> np.ndarray:
        """P_J x, without building P_J."""
        return x - self.row_space.T @ (self.row_space @ x)


def _rank(singular_values: np.ndarray, rank_tolerance: float) -> int:
    if singular_values.size == 0 or singular_values[0] <= 0.0:
        return 0
    return int(np.count_nonzero(singular_values > rank_tolerance * singular_values[0]))


def pseudo_inverse(J: np.ndarray, rank_tolerance: float = DEFAULT_RANK_TOLERANCE) -> PseudoInverse:
    """J^+ and P_J from one economy SVD. Singular values at or below rank_tolerance * s_max
    are treated as zero, so a rank drop (a singular configuration) gives a projector onto
    the larger null space instead of a blow-up."""
    U, s, Vt = np.linalg.svd(J, full_matrices=True)
    r = _rank(s, rank_tolerance)
    Vr, Ur = Vt[:r], U[:, :r]
    pinv = (Vr.T / s[:r]) @ Ur.T
    return PseudoInverse(pinv, Vr, r, Vt[r:].T)


def damped_pseudo_inverse(
    J: np.ndarray,
    max_damping: float = 0.05,
    singular_region: float = 0.05,
    rank_tolerance: float = DEFAULT_RANK_TOLERANCE,
    null_space: bool = False,
) -> PseudoInverse:
    """Damped least squares with damping that switches on only near a singularity
    (Nakamura & Hanafusa; Maciejewski & Klein): lambda^2 = (1 - (s_min/eps)^2) lambda_max^2
    when s_min < eps, else 0; J^+ = sum s_i / (s_i^2 + lambda^2) v_i u_i^T. The projector
    stays the exact one of the rank-truncated J (damped J^+ J is not idempotent).

    One factorisation, compiled: a Cholesky of J J^T (or J^T J), or a QR when the null-space
    basis is wanted, which proves s_min >= eps on most steps (J^+ is then the exact one);
    the SVD otherwise."""
    m, n = J.shape
    if m == 0 or n == 0:  # no rows, or no freedom (a self-motion with no null space)
        return PseudoInverse(np.zeros((n, m)), np.zeros((0, n)), 0, np.eye(n))
    J = np.ascontiguousarray(J, dtype=np.float64)
    wanted = null_space and m < n
    try:
        exact, pinv, row_space, basis = (
            _full_rank_by_qr(J, singular_region, rank_tolerance)
            if wanted
            else _full_rank_by_cholesky(J, singular_region, rank_tolerance)
        )
    except np.linalg.LinAlgError:  # not positive definite: rank-deficient
        exact = False
    if exact:
        rank = min(m, n)
        return PseudoInverse(pinv, row_space, rank, basis if wanted else _empty_basis(J))
    pinv, row_space, basis, rank = _damped_by_svd(J, max_damping, singular_region, rank_tolerance)
    return PseudoInverse(pinv, row_space, rank, basis)


def _empty_basis(J: np.ndarray) -> np.ndarray | None:
    """A tall J of full column rank has no null space; a wide one's basis was not asked for."""
    m, n = J.shape
    return np.zeros((n, 0)) if m >= n else None


@njit(cache=True)
def _damped_by_svd(J, max_damping, singular_region, rank_tolerance):
    m, n = J.shape
    if m < n:  # the whole V, for the null space
        U, s, Vt = np.linalg.svd(J, full_matrices=True)
    else:
        U, s, Vt = np.linalg.svd(J, full_matrices=False)
    r = 0
    if s.size and s[0] > 0.0:
        for i in range(s.size):
            if s[i] > rank_tolerance * s[0]:
                r += 1
    # Near a singularity: the smallest singular value of J's rank is small. Directions J
    # has no rank in (more rows than rank) are no singularity: they get no gain at all,
    # and no damping.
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
    return pinv, row_space, np.ascontiguousarray(Vt[r:].T), r


@njit(cache=True)
def _lower_triangular_inverse(L):
    """L^-1 of a lower-triangular L with a non-zero diagonal (forward substitution)."""
    k = L.shape[0]
    L_inv = np.zeros((k, k))
    for j in range(k):
        L_inv[j, j] = 1.0 / L[j, j]
        for i in range(j + 1, k):
            total = 0.0
            for c in range(j, i):
                total += L[i, c] * L_inv[c, j]
            L_inv[i, j] = -total / L[i, i]
    return L_inv


@njit(cache=True)
def _undamped(L, L_inv, singular_region, rank_tolerance):
    """Whether J (with s(J) = s(L)) has full rank and no singular value below
    `singular_region`, shown by 1 / |L^-1|_F <= s_min <= s_max <= |L|_F."""
    norm2 = inverse_norm2 = 0.0
    for i in range(L.shape[0]):
        for j in range(i + 1):
            norm2 += L[i, j] * L[i, j]
            inverse_norm2 += L_inv[i, j] * L_inv[i, j]
    s_min_bound = 1.0 / math.sqrt(inverse_norm2)
    return s_min_bound >= singular_region and s_min_bound > rank_tolerance * math.sqrt(norm2)


@njit(cache=True)
def _full_rank_by_cholesky(J, singular_region, rank_tolerance):
    """(shown, J^+, row-space basis, unused) from J J^T = L L^T (wide J: J = L W with W = L^-1 J
    orthonormal rows, J^+ = W^T L^-1), or J^T J = L L^T (tall J: J^+ = L^-T L^-1 J^T)."""
    m, n = J.shape
    wide = m <= n
    L = np.linalg.cholesky(J @ J.T if wide else J.T @ J)
    L_inv = _lower_triangular_inverse(L)
    shown = _undamped(L, L_inv, singular_region, rank_tolerance)
    if wide:
        row_space = L_inv @ J
        return shown, row_space.T @ L_inv, row_space, np.zeros((n, 0))
    return shown, L_inv.T @ (L_inv @ J.T), np.eye(n), np.zeros((n, 0))


@njit(cache=True)
def _full_rank_by_qr(J, singular_region, rank_tolerance):
    """(shown, J^+, row-space basis, null-space basis) of a wide J from [J^T 0] = Q R: Q's
    first m columns span J's row space, the rest its null space; J = L Q_1^T with L = R_1^T,
    J^+ = Q_1 L^-1."""
    m, n = J.shape
    A = np.zeros((n, n))
    A[:, :m] = J.T
    Q, R = np.linalg.qr(A)
    L = np.ascontiguousarray(R[:m, :m].T)
    for i in range(m):
        if L[i, i] == 0.0:
            return False, np.zeros((n, m)), np.zeros((m, n)), np.zeros((n, 0))
    L_inv = _lower_triangular_inverse(L)
    shown = _undamped(L, L_inv, singular_region, rank_tolerance)
    Q1 = np.ascontiguousarray(Q[:, :m])
    return shown, Q1 @ L_inv, np.ascontiguousarray(Q1.T), np.ascontiguousarray(Q[:, m:])
