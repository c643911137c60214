"""The controller's reading of the samples: between two samples, the quintic through both
ends' positions, velocities and accelerations (ROS 2's joint_trajectory_controller when all
three are given), read at the controller's rate (1 kHz, as Franka and UR controllers run).

`worst_rates` gives the largest |velocity|, |acceleration| and |jerk| of that reading per
joint against the limits; both the timing (which tightens until they hold) and the verifier
(which promises them) read the samples through it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

CONTROLLER_RATE = 1000.0  # Hz
CHUNK = 2048  # sample intervals read at a time (bounds the memory of a long trajectory)

# The quintic Hermite basis on u in [0, 1] as monomial coefficients (rows: the basis
# functions for q0, v0 h, a0 h^2, a1 h^2, v1 h, q1; columns: u^0 .. u^5).
_BASIS = np.array(
    [
        [1.0, 0.0, 0.0, -10.0, 15.0, -6.0],
        [0.0, 1.0, 0.0, -6.0, 8.0, -3.0],
        [0.0, 0.0, 0.5, -1.5, 1.5, -0.5],
        [0.0, 0.0, 0.0, 0.5, -1.0, 0.5],
        [0.0, 0.0, 0.0, -4.0, 7.0, -3.0],
        [0.0, 0.0, 0.0, 10.0, -15.0, 6.0],
    ]
)


def _power_derivatives(u: np.ndarray, order: int) -> np.ndarray:
    """(D, 6): d^order/du^order of u^0 .. u^5 at u."""
    out = np.zeros((u.size, 6))
    for p in range(order, 6):
        out[:, p] = math.perm(p, order) * u ** (p - order)
    return out


def probe_density(times: np.ndarray) -> int:
    """Probe points per interval so that the probe is at least as dense as 1 kHz."""
    widest = float(np.diff(times).max(initial=0.0))
    return max(1, int(math.ceil(widest * CONTROLLER_RATE - 1e-9)))


@dataclass(frozen=True)
class Rates:
    """The largest |rate| / limit per joint of the reading (velocity, acceleration, jerk;
    jerk 0 where no limit is given), and the first time each goes past `threshold`."""

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    first_over: dict[str, tuple[float, int, float]]  # kind -> (time, joint, value)
    # (I, 3): each interval's worst velocity, acceleration and jerk ratio over the joints
    intervals: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    def worst(self) -> tuple[float, float, float]:
        return (
            float(self.velocity.max(initial=0.0)),
            float(self.acceleration.max(initial=0.0)),
            float(self.jerk.max(initial=0.0)),
        )


def _quadratic_roots(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both real roots of a u^2 + b u + c = 0 per entry (stable formula; the linear root where
    a vanishes); 0 where there is none (an end of the interval, which is a candidate anyway)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        discriminant = b * b - 4.0 * a * c
        q = -0.5 * (b + np.copysign(np.sqrt(np.maximum(discriminant, 0.0)), b))
        first = np.where(a != 0.0, q / a, np.where(b != 0.0, -c / b, 0.0))
        second = np.where(q != 0.0, c / q, 0.0)
        real = discriminant >= 0.0
        first = np.where(real & np.isfinite(first), first, 0.0)
        second = np.where(real & np.isfinite(second), second, 0.0)
    return np.clip(first, 0.0, 1.0), np.clip(second, 0.0, 1.0)


def _extremes(coefficients: np.ndarray, candidates: list[np.ndarray], h: np.ndarray, order: int):
    """The largest |d^order q / dt^order| of each interval's quintic (coefficients (6, I, N)
    of u^0..u^5) over the candidate u's (each (I, N)): (its size, the u where it is, its
    signed value)."""
    best = np.full(coefficients.shape[1:], -1.0)
    where, signed = np.zeros(coefficients.shape[1:]), np.zeros(coefficients.shape[1:])
    for u in candidates:
        value = np.zeros_like(u)
        for p in range(5, order - 1, -1):  # Horner on the order-th derivative
            value = value * u + math.perm(p, order) * coefficients[p]
        value = value / (h**order)[:, None]
        better = np.abs(value) > best
        best = np.where(better, np.abs(value), best)
        where, signed = np.where(better, u, where), np.where(better, value, signed)
    return best, where, signed


KINDS = ("velocity", "acceleration", "jerk")


def _interval_extremes(times, q, v, a, k, h, u, velocity_basis, limits):
    """For intervals k: per kind (velocity, acceleration, and jerk where limited), each
    joint's (worst ratio, u where it is, signed value)."""
    velocity_limit, acceleration_limit, jerk = limits
    hh, hv = (h * h)[:, None], h[:, None]
    terms = np.stack([q[k], v[k] * hv, a[k] * hh, a[k + 1] * hh, v[k + 1] * hv, q[k + 1]])
    velocities = np.einsum("dc,cin->idn", velocity_basis, terms) / h[:, None, None]
    ratio = np.abs(velocities) / velocity_limit  # (I, D+1, N)
    at = np.argmax(ratio, axis=1)  # (I, N)
    signed = np.take_along_axis(velocities, at[:, None, :], axis=1)[:, 0, :]
    found = [(ratio.max(axis=1), u[at], signed)]
    coefficients = np.einsum("cp,cin->pin", _BASIS, terms)  # (6, I, N): u^0 .. u^5
    zero, one = np.zeros(coefficients.shape[1:]), np.ones(coefficients.shape[1:])
    roots = _quadratic_roots(60.0 * coefficients[5], 24.0 * coefficients[4], 6.0 * coefficients[3])
    peak, where, signed = _extremes(coefficients, [zero, one, *roots], h, 2)
    found.append((peak / acceleration_limit, where, signed))
    if jerk is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            vertex = np.clip(np.nan_to_num(-coefficients[4] / (5.0 * coefficients[5])), 0.0, 1.0)
        peak, where, signed = _extremes(coefficients, [zero, one, vertex], h, 3)
        found.append((peak / jerk, where, signed))
    return found


def worst_rates(
    times: np.ndarray,
    q: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    velocity_limit: np.ndarray,
    acceleration_limit: np.ndarray,
    jerk_limit: np.ndarray | None = None,
    first: int = 0,
    last: int | None = None,
    threshold: float = 1.0,
) -> Rates:
    """The reading from sample `first` to `last` against the limits: its velocity at the
    probe points u = k / D of every interval (D from `probe_density`: every millisecond or
    denser, the samples included), its acceleration and jerk exactly (their extremes on each
    interval: the ends, and where the next derivative vanishes), so that the verdict does
    not depend on a controller's clock phase. jerk_limit: inf (or None) where a joint has
    none."""
    last = len(times) - 1 if last is None else last
    n = q.shape[1]
    worst = [np.zeros(n), np.zeros(n), np.zeros(n)]
    first_over: dict[str, tuple[float, int, float]] = {}
    if last <= first:
        worst[0][:] = np.abs(v[first]) / velocity_limit
        worst[1][:] = np.abs(a[first]) / acceleration_limit
        return Rates(worst[0], worst[1], worst[2], first_over, np.zeros((0, 3)))
    density = probe_density(times[first : last + 1])
    u = np.arange(density + 1) / density  # both ends: the next interval starts on the last
    velocity_basis = _power_derivatives(u, 1) @ _BASIS.T  # (D+1, 6)
    jerk = None if jerk_limit is None else np.asarray(jerk_limit, dtype=float)
    if jerk is not None and not np.isfinite(jerk).any():
        jerk = None
    limits = (velocity_limit, acceleration_limit, jerk)
    intervals = np.zeros((last - first, 3))
    for start in range(first, last, CHUNK):
        k = np.arange(start, min(start + CHUNK, last))
        h = times[k + 1] - times[k]  # (I,)
        found = _interval_extremes(times, q, v, a, k, h, u, velocity_basis, limits)
        for index, (kind, (ratios, where, values)) in enumerate(zip(KINDS, found)):
            np.maximum(worst[index], ratios.max(axis=0), out=worst[index])
            intervals[k - first, index] = ratios.max(axis=1)
            if kind not in first_over:
                over = np.argwhere(ratios > threshold)
                if over.size:
                    i, j = (int(x) for x in over[0])
                    t = float(times[k[i]] + h[i] * where[i, j])
                    first_over[kind] = (t, j, float(values[i, j]))
    return Rates(worst[0], worst[1], worst[2], first_over, intervals)
