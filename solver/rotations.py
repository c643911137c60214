"""SO(3) exp and log and pose errors, compiled for the step loop (pinocchio's exp3 / log3 are
the reference they are tested against; their Python call costs more than the arithmetic)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_SMALL_ANGLE = 1e-4  # rad: below it, the series of sin(t)/t and (1 - cos t)/t^2


@njit(cache=True)
def exp3(phi):
    """R = exp([phi]x) (Rodrigues)."""
    theta2 = phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2]
    theta = math.sqrt(theta2)
    if theta < _SMALL_ANGLE:
        a = 1.0 - theta2 / 6.0
        b = 0.5 - theta2 / 24.0
    else:
        a = math.sin(theta) / theta
        b = (1.0 - math.cos(theta)) / theta2
    x, y, z = phi[0], phi[1], phi[2]
    R = np.empty((3, 3))
    R[0, 0] = 1.0 - b * (y * y + z * z)
    R[1, 1] = 1.0 - b * (x * x + z * z)
    R[2, 2] = 1.0 - b * (x * x + y * y)
    R[0, 1] = b * x * y - a * z
    R[1, 0] = b * x * y + a * z
    R[0, 2] = b * x * z + a * y
    R[2, 0] = b * x * z - a * y
    R[1, 2] = b * y * z - a * x
    R[2, 1] = b * y * z + a * x
    return R


@njit(cache=True)
def log3(R):
    """phi with exp([phi]x) = R, |phi| in [0, pi]: the angle from atan2(sin, cos), the axis
    from R's skew part up to a quarter turn, from its symmetric part past it (where the skew
    part, sin(theta) a, loses its digits near a half turn)."""
    w0 = 0.5 * (R[2, 1] - R[1, 2])
    w1 = 0.5 * (R[0, 2] - R[2, 0])
    w2 = 0.5 * (R[1, 0] - R[0, 1])
    sine = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    cosine = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    theta = math.atan2(sine, cosine)
    phi = np.empty(3)
    if cosine >= 0.0:
        scale = 1.0 + theta * theta / 6.0 if theta < _SMALL_ANGLE else theta / sine
        phi[0], phi[1], phi[2] = scale * w0, scale * w1, scale * w2
        return phi
    # R + R^T = 2 cos I + 2 (1 - cos) a a^T; the largest diagonal gives a.
    k = 0
    for i in range(1, 3):
        if R[i, i] > R[k, k]:
            k = i
    one_minus_cos = 1.0 - cosine
    axis = np.empty(3)
    axis[k] = math.sqrt(max((R[k, k] - cosine) / one_minus_cos, 0.0))
    for i in range(3):
        if i != k:
            axis[i] = 0.5 * (R[i, k] + R[k, i]) / (one_minus_cos * axis[k])
    norm = math.sqrt(axis[0] ** 2 + axis[1] ** 2 + axis[2] ** 2)
    # The sign: the skew part is sin(theta) a.
    if axis[0] * w0 + axis[1] * w1 + axis[2] * w2 < 0.0:
        norm = -norm
    for i in range(3):
        phi[i] = theta * axis[i] / norm
    return phi


@njit(cache=True)
def pose_error(R_target, p_target, R, p):
    """[p_t - p; log3(R_t R^T)]: the relative twist that closes the gap in unit time."""
    error = np.empty(6)
    error[:3] = p_target - p
    error[3:] = log3(R_target @ R.T)
    return error


@njit(cache=True)
def follow_rows(R_ahead, p_ahead, R_target, p_target, R, p, seconds, gains):
    """A followed reference's rows for one step (eq. 9's right-hand side): the feed-forward
    secant twist from the target to the sample ahead over the step, the error from the
    current pose (R, p) to the target, and the feedback gains * error."""
    feedforward = pose_error(R_ahead, p_ahead, R_target, p_target) / seconds
    error = pose_error(R_target, p_target, R, p)
    return feedforward, error, gains * error
