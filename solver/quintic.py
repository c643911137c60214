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
    """The reading from sample `first` to `last` at the probe points u = k / D of every
    interval (D from `probe_density`: every millisecond or denser, the samples included),
    its rates against the limits. jerk_limit: inf (or None) where a joint has none."""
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
    derivatives = [_power_derivatives(u, order) @ _BASIS.T for order in (1, 2, 3)]  # (D+1, 6)
    jerk = None if jerk_limit is None else np.asarray(jerk_limit, dtype=float)
    checks = [("velocity", velocity_limit, 1), ("acceleration", acceleration_limit, 2)]
    if jerk is not None and np.isfinite(jerk).any():
        checks.append(("jerk", jerk, 3))
    intervals = np.zeros((last - first, 3))
    for start in range(first, last, CHUNK):
        k = np.arange(start, min(start + CHUNK, last))
        h = times[k + 1] - times[k]  # (I,)
        hh = (h * h)[:, None]
        hv = h[:, None]
        terms = np.stack([q[k], v[k] * hv, a[k] * hh, a[k + 1] * hh, v[k + 1] * hv, q[k + 1]])
        for kind, limit, order in checks:
            values = np.einsum("dc,cin->idn", derivatives[order - 1], terms)
            values /= (h**order)[:, None, None]
            ratio = np.abs(values) / limit  # (I, D+1, N); inf limits give 0
            index = {"velocity": 0, "acceleration": 1, "jerk": 2}[kind]
            np.maximum(worst[index], ratio.max(axis=(0, 1)), out=worst[index])
            intervals[k - first, index] = ratio.max(axis=(1, 2))
            if kind not in first_over:
                over = np.argwhere(ratio > threshold)
                if over.size:
                    i, d, j = (int(x) for x in over[0])
                    t = float(times[k[i]] + h[i] * u[d])
                    first_over[kind] = (t, j, float(values[i, d, j]))
    return Rates(worst[0], worst[1], worst[2], first_over, intervals)
