"""The HQP's compiled kernels (numba): the small loops numpy would spend tens of calls on,
once or twice per step (the closed-form hierarchy, a level's QP matrices, the time scale and
the final clip). Compiled on first use and cached on disk (NUMBA_CACHE_DIR, or __pycache__)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

EQUALITY = 5  # DAQP's sense for an equality row


@njit(cache=True)
def _normal_equations(A, b, damping):
    """H = A'A + damping I and f = -A'b, by loops (the matrices are a few rows of N)."""
    m, n = A.shape
    H, f = np.zeros((n, n)), np.zeros(n)
    for r in range(m):
        for i in range(n):
            a_ri = A[r, i]
            if a_ri != 0.0:
                f[i] -= a_ri * b[r]
                for j in range(n):
                    H[i, j] += a_ri * A[r, j]
    for i in range(n):
        H[i, i] += damping
    return H, f


@njit(cache=True)
def level_qp(A, b, damping, equal_A, equal_b, lower, upper, G, g):
    """One level of the hierarchy as DAQP's dense QP: min 1/2 x'Hx + f'x with
    H = A'A + mu I, f = -A'b, subject to lower <= x <= upper (its simple bounds),
    G x <= g and equal_A x = equal_b. Returns (H, f, M, bupper, blower, sense)."""
    n = lower.size
    H, f = _normal_equations(A, b, damping)
    m_G, m_E = G.shape[0], equal_A.shape[0]
    M = np.empty((m_G + m_E, n))
    M[:m_G] = G
    M[m_G:] = equal_A
    total = n + m_G + m_E
    bupper, blower = np.empty(total), np.empty(total)
    bupper[:n], blower[:n] = upper, lower
    bupper[n : n + m_G], blower[n : n + m_G] = g, -1e30
    bupper[n + m_G :], blower[n + m_G :] = equal_b, equal_b
    sense = np.zeros(total, np.int32)
    sense[n + m_G :] = EQUALITY
    return H, f, M, bupper, blower, sense


@njit(cache=True)
def time_scale(J, feedforward, feedback, qdot, velocity, acceleration, h, G, g):
    """The largest s in [0, 1] keeping x = x_prev + J^+ (s ff + fb - J x_prev) within the
    speed bounds (velocity, acceleration from x_prev) and G x <= g (J^+ = J' (J J' + 1e-9 I)^-1)."""
    JJt = J @ J.T
    for i in range(JJt.shape[0]):
        JJt[i, i] += 1e-9
    rhs = np.empty((J.shape[0], 2))
    rhs[:, 0] = feedforward
    rhs[:, 1] = feedback - J @ qdot
    x = J.T @ np.linalg.solve(JJt, rhs)
    x_ff = x[:, 0].copy()
    x_fb = x[:, 1] + qdot
    scale = 1.0
    for i in range(qdot.size):
        v, a = velocity[i], acceleration[i]
        if x_ff[i] > 1e-12:
            scale = min(scale, (min(v, qdot[i] + a * h) - x_fb[i]) / x_ff[i])
        elif x_ff[i] < -1e-12:
            scale = min(scale, (max(-v, qdot[i] - a * h) - x_fb[i]) / x_ff[i])
    if G.shape[0]:
        g_ff, g_fb = G @ x_ff, G @ x_fb
        for k in range(g.size):
            if g_ff[k] > 1e-12:
                scale = min(scale, (g[k] - g_fb[k]) / g_ff[k])
    return min(max(scale, 0.0), 1.0)


@njit(cache=True)
def finish(x, lower, upper, A, b, starts, tolerance):
    """x clipped to [lower, upper] (solver noise within tolerance); the joints at their
    upper and at their lower bound (within tolerance (1 + |bound|)); and each level's
    residual ||A_k x - b_k|| (rows starts[k]:starts[k + 1])."""
    n = x.size
    clipped = np.empty(n)
    at_upper, at_lower = np.empty(n, np.int64), np.empty(n, np.int64)
    n_upper = n_lower = 0
    for i in range(n):
        clipped[i] = min(max(x[i], lower[i]), upper[i])
        if upper[i] - clipped[i] <= tolerance * (1.0 + abs(upper[i])):
            at_upper[n_upper] = i
            n_upper += 1
        if clipped[i] - lower[i] <= tolerance * (1.0 + abs(lower[i])):
            at_lower[n_lower] = i
            n_lower += 1
    residuals = np.empty(starts.size - 1)
    for k in range(starts.size - 1):
        total = 0.0
        for r in range(starts[k], starts[k + 1]):
            value = -b[r]
            for j in range(n):
                value += A[r, j] * clipped[j]
            total += value * value
        residuals[k] = math.sqrt(total)
    return clipped, at_upper[:n_upper], at_lower[:n_lower], residuals


@njit(cache=True)
def _forward_substitution(L, B):
    """L^-1 B for lower-triangular L (B: n x k)."""
    n, k = B.shape
    Y = np.empty((n, k))
    for c in range(k):
        for i in range(n):
            total = B[i, c]
            for j in range(i):
                total -= L[i, j] * Y[j, c]
            Y[i, c] = total / L[i, i]
    return Y


@njit(cache=True)
def _backward_substitution(L, y):
    """L^-T y for lower-triangular L."""
    n = y.size
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        total = y[i]
        for j in range(i + 1, n):
            total -= L[j, i] * x[j]
        x[i] = total / L[i, i]
    return x


@njit(cache=True)
def _equality_constrained_minimum(H, f, E, e):
    """argmin 1/2 x'Hx + f'x s.t. E x = e, H positive definite, E of full row rank, by the
    Schur complement: with H = L L', W = L^-1 E', w = L^-1 f, (W'W) lambda = e + W'w and
    x = L^-T (W lambda - w). Raises LinAlgError when E's rows are dependent."""
    n, m = f.size, e.size
    L = np.linalg.cholesky(H)
    B = np.empty((n, m + 1))
    B[:, :m] = E.T
    B[:, m] = f
    Y = _forward_substitution(L, B)  # [W w]
    u = -Y[:, m]
    if m:
        S, r = np.empty((m, m)), e.copy()
        for i in range(m):
            for j in range(i + 1):
                total = 0.0
                for k in range(n):
                    total += Y[k, i] * Y[k, j]
                S[i, j] = S[j, i] = total
            for k in range(n):
                r[i] += Y[k, i] * Y[k, m]
        C = np.linalg.cholesky(S)
        multipliers = _backward_substitution(C, _forward_substitution(C, r.reshape(m, 1))[:, 0])
        for k in range(n):
            for i in range(m):
                u[k] += Y[k, i] * multipliers[i]
    return _backward_substitution(L, u)


@njit(cache=True)
def equality_hierarchy(A, b, starts, damping, lower, upper, G, g, tolerance):
    """The hierarchy with no hard constraint active, in closed form: level 1 (rows
    starts[0]:starts[1] of A, b) exactly, as equality constraints; each next level k the
    equality-constrained least squares min ||A_k x - b_k||^2 + mu_k ||x||^2 with every row
    above held at the value it reached (one Schur-complement solve); then min ||x||^2 if freedom is
    left. Returns (x, True) when that point satisfies every hard constraint (within
    tolerance) and is well posed: then it is the lexicographic QPs' optimum too. Otherwise
    (x, False), and the QPs decide."""
    n = lower.size
    levels = damping.size
    x = np.zeros(n)
    frozen = starts[1]
    values = b[:frozen].copy()
    k = 1
    while True:
        if k < levels:
            H, f = _normal_equations(
                A[starts[k] : starts[k + 1]], b[starts[k] : starts[k + 1]], damping[k]
            )
        else:
            H, f = np.eye(n), np.zeros(n)
        x = _equality_constrained_minimum(H, f, A[:frozen], values)
        for i in range(n):
            if not math.isfinite(x[i]):
                return x, False
        scale = 1.0
        for r in range(frozen):
            scale = max(scale, abs(values[r]))
        for r in range(frozen):
            if abs(A[r] @ x - values[r]) > 1e-9 * scale:
                return x, False  # a dependent or singular set of rows: leave it to the QPs
        if k >= levels:
            break
        rows = starts[k + 1] - starts[k]
        if frozen + rows >= n:
            break
        grown = np.empty(frozen + rows)
        grown[:frozen] = values
        grown[frozen:] = A[starts[k] : starts[k + 1]] @ x
        values, frozen, k = grown, frozen + rows, k + 1
    for i in range(n):
        if x[i] > upper[i] + tolerance * (1.0 + abs(upper[i])) or x[i] < lower[i] - tolerance * (
            1.0 + abs(lower[i])
        ):
            return x, False
    if G.shape[0]:
        Gx = G @ x
        for r in range(g.size):
            if Gx[r] > g[r] + tolerance * (1.0 + abs(g[r])):
                return x, False
    return x, True


@njit(cache=True)
def primary_closed_form(
    J,
    feedforward,
    feedback,
    tracking,
    qdot,
    velocity,
    acceleration,
    h,
    lower,
    upper,
    tolerance,
    active_tolerance,
):
    """A hierarchy of one equality primary, J x = s ff + fb, and the damping level, under
    joint bounds alone: the time scale s (1 when not tracking), then the closed form (the
    min-norm x, equality_hierarchy's answer for this shape) and `finish`, in one call.
    Returns (s, ok, x, at_upper, at_lower, residual); ok False when the closed form leaves
    the bounds or the rows are dependent (the general path decides)."""
    no_rows, no_bounds = np.zeros((0, qdot.size)), np.zeros(0)
    s = 1.0
    if tracking:
        s = time_scale(
            J, feedforward, feedback, qdot, velocity, acceleration, h, no_rows, no_bounds
        )
    z = s * feedforward + feedback
    starts = np.array([0, z.size])
    x, ok = equality_hierarchy(
        J, z, starts, np.zeros(1), lower, upper, no_rows, no_bounds, tolerance
    )
    if not ok:
        return s, False, x, np.zeros(0, np.int64), np.zeros(0, np.int64), 0.0
    clipped, at_upper, at_lower, residuals = finish(x, lower, upper, J, z, starts, active_tolerance)
    return s, True, clipped, at_upper, at_lower, residuals[0]
