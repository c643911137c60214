"""Compiled (numba) kernels of the integration step: the small per-joint loops that numpy
would spend tens of calls on (J_R's assembly and the criterion rows in both modes; the
speed bounds, the closed-form hierarchy, the level QPs' matrices and the time scale in
hqp mode). Each runs once or twice per step, thousands of times per request; kinematics
stay with pinocchio and the QPs with the solvers.

Compiled on first use and cached on disk (NUMBA_CACHE_DIR, or __pycache__ beside this file).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# Which candidate sets a joint's speed bound (HardLimits in the planner).
VELOCITY, POSITION, BRAKING, ACCELERATION = 0, 1, 2, 3
EQUALITY = 5  # DAQP's sense for an equality row


@njit(cache=True)
def relative_jacobian(R, p, J1, J2):
    """J_R = diag(R, R) J2 - [I -[p]x; 0 I] J1 for T_R = (R, p) and the tools' local
    Jacobians J1, J2 (see jacobians.KinematicState.relative_jacobian)."""
    n = J1.shape[1]
    J = np.empty((6, n))
    for c in range(n):
        v1, w1 = J1[:3, c], J1[3:, c]
        for i in range(3):
            J[i, c] = R[i, 0] * J2[0, c] + R[i, 1] * J2[1, c] + R[i, 2] * J2[2, c] - v1[i]
            J[3 + i, c] = R[i, 0] * J2[3, c] + R[i, 1] * J2[4, c] + R[i, 2] * J2[5, c] - w1[i]
        # - (-[p]x w1) = p x w1
        J[0, c] += p[1] * w1[2] - p[2] * w1[1]
        J[1, c] += p[2] * w1[0] - p[0] * w1[2]
        J[2, c] += p[0] * w1[1] - p[1] * w1[0]
    return J


@njit(cache=True)
def velocity_bounds(q, qdot, lower, upper, velocity, acceleration, h):
    """Per joint, bounds on qdot over a step of h: the velocity limit; the room left to the
    position limits (room / h, and the braking speed a (sqrt(h^2 + 2 room / a) - h) that
    still stops in time); the acceleration limit from the last step's qdot. Where braking
    within the acceleration limit is impossible, position wins. Returns (lower, upper,
    lower_kind, upper_kind), kinds among VELOCITY, POSITION, BRAKING, ACCELERATION."""
    n = q.size
    lo, up = np.empty(n), np.empty(n)
    lo_kind, up_kind = np.empty(n, np.int8), np.empty(n, np.int8)
    for i in range(n):
        v, a = velocity[i], acceleration[i]
        room_up, room_down = max(upper[i] - q[i], 0.0), max(q[i] - lower[i], 0.0)
        candidates_up = (
            v,
            room_up / h,
            a * (math.sqrt(h * h + 2.0 * room_up / a) - h),
            qdot[i] + a * h,
        )
        candidates_down = (
            v,
            room_down / h,
            a * (math.sqrt(h * h + 2.0 * room_down / a) - h),
            a * h - qdot[i],
        )
        best_up, best_down = 0, 0
        for k in range(1, 4):
            if candidates_up[k] < candidates_up[best_up]:
                best_up = k
            if candidates_down[k] < candidates_down[best_down]:
                best_down = k
        up[i], lo[i] = candidates_up[best_up], -candidates_down[best_down]
        up_kind[i], lo_kind[i] = best_up, best_down
        if lo[i] > up[i]:  # cannot brake within the acceleration limit
            safe = min(max(qdot[i], -min(v, room_down / h)), min(v, room_up / h))
            lo[i] = up[i] = safe
            lo_kind[i] = up_kind[i] = POSITION
    return lo, up, lo_kind, up_kind


@njit(cache=True)
def joint_limit_requests(q, lower, upper, gain, threshold, cap):
    """Lewis eq. 15 per bounded joint: z_i = -gain dH/dq_i (rad/s) with
    H_i = (u - l)^2 / (4 (u - q)(q - l)), which grows without bound at the limits (Zghal,
    Dubey & Euler 1990), capped at `cap`, and `cap` back inwards outside the limits. Returns
    the joints whose |z_i| >= threshold (the paper's dropping rule) as rows e_i^T, and z."""
    n = q.size
    indices, z = np.empty(n, np.int64), np.empty(n)
    count = 0
    for i in range(n):
        lo, hi, x = lower[i], upper[i], q[i]
        if not (math.isfinite(lo) and math.isfinite(hi)):
            continue
        if x >= hi:
            value = -cap
        elif x <= lo:
            value = cap
        else:
            to_upper, to_lower = hi - x, x - lo
            denominator = 4.0 * to_upper * to_upper * to_lower * to_lower
            if denominator > 0.0:
                gradient = (hi - lo) ** 2 * (to_lower - to_upper) / denominator
                value = min(max(-gain * gradient, -cap), cap)
            else:  # within ~1e-80 of a limit (the product underflows): pushed back as at it
                value = cap if to_lower < to_upper else -cap
        if abs(value) >= threshold:
            indices[count], z[count] = i, value
            count += 1
    J = np.zeros((count, n))
    for r in range(count):
        J[r, indices[r]] = 1.0
    return J, z[:count]


@njit(cache=True)
def pointing_rows(R, axis, world_axis, angular_jacobian, gain):
    """Section 5's pointing constraint: rows b_k^T J_w for an orthonormal pair b_1, b_2
    perpendicular to the tool axis u = R a, and z_k = gain angle b_k . (u x w) / |u x w|.
    At exactly opposite axes any perpendicular turn works: b_1 is used."""
    u = R @ axis
    k = 0
    for i in range(1, 3):
        if abs(u[i]) < abs(u[k]):
            k = i
    helper = np.zeros(3)
    helper[k] = 1.0
    b1 = np.cross(u, helper)
    b1 /= math.sqrt(b1 @ b1)
    b2 = np.cross(u, b1)
    normal = np.cross(u, world_axis)
    sine = math.sqrt(normal @ normal)
    angle = math.atan2(sine, u @ world_axis)
    if sine > 1e-12:
        omega = normal * (angle / sine)
    elif angle > 1.0:
        omega = b1 * angle
    else:
        omega = np.zeros(3)
    rows = np.empty((2, angular_jacobian.shape[1]))
    rows[0] = b1 @ angular_jacobian
    rows[1] = b2 @ angular_jacobian
    z = np.empty(2)
    z[0], z[1] = gain * (b1 @ omega), gain * (b2 @ omega)
    return rows, z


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
