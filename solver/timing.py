"""Geometric joint path -> timestamps, velocities and accelerations.

The integration timing: point k at k * step (the planner already scaled each step to the
velocity limits), velocities and accelerations by central differences, at rest at both ends.
"""

from __future__ import annotations

import numpy as np


def integration_timing(path: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    times = np.arange(len(path)) * step
    velocities = np.zeros_like(path)
    accelerations = np.zeros_like(path)
    if len(path) >= 3:
        velocities[1:-1] = (path[2:] - path[:-2]) / (2 * step)
        accelerations[1:-1] = (path[2:] - 2 * path[1:-1] + path[:-2]) / step**2
    return times, velocities, accelerations
