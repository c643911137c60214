"""Bounding-sphere bounds: the cheap lower bound of a pair's distance that lets clearance
skip pairs before coal is asked."""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def sphere_gaps(centers_a, extent_a, centers_b, extent_b, first, second):
    """|c_a[first[k]] - c_b[second[k]]| - e_a[first[k]] - e_b[second[k]] for each pair k:
    a lower bound of the pair's distance (bounding spheres)."""
    gaps = np.empty(first.size)
    for k in range(first.size):
        i, j = first[k], second[k]
        dx = centers_a[i, 0] - centers_b[j, 0]
        dy = centers_a[i, 1] - centers_b[j, 1]
        dz = centers_a[i, 2] - centers_b[j, 2]
        gaps[k] = math.sqrt(dx * dx + dy * dy + dz * dz) - extent_a[i] - extent_b[j]
    return gaps


def pair_index(pairs: list[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray]:
    """Two index arrays (empty when there is no pair, e.g. one-link arms)."""
    return (
        np.array([i for i, _ in pairs], dtype=np.int64),
        np.array([j for _, j in pairs], dtype=np.int64),
    )
