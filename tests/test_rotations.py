"""The step loop's compiled exp3 / log3 / pose error against pinocchio's, over the whole range
of angles: near zero, generic, and near and at a half turn."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from solver import rotations


def random_axis(rng) -> np.ndarray:
    axis = rng.normal(size=3)
    return axis / np.linalg.norm(axis)


ANGLES = [0.0, 1e-12, 1e-7, 1e-4 * 0.999, 1e-4 * 1.001, 0.3, 1.0, 2.5, math.pi - 1e-3,
          math.pi - 1e-5 * 0.999, math.pi - 1e-5 * 1.001, math.pi - 1e-8, math.pi - 1e-12, math.pi]


def test_exp3_is_pinocchios(rng):
    for angle in ANGLES:
        for _ in range(20):
            phi = angle * random_axis(rng)
            assert np.abs(rotations.exp3(phi) - pin.exp3(phi)).max() <= 1e-15


def test_log3_inverts_exp3_like_pinocchios(rng):
    for angle in ANGLES:
        for _ in range(20):
            R = pin.exp3(angle * random_axis(rng))
            ours, theirs = rotations.log3(R), pin.log3(R)
            assert abs(np.linalg.norm(ours) - min(angle, math.pi)) <= 1e-9
            # Same rotation back; at a half turn either sign of the axis is right.
            assert np.abs(pin.exp3(ours) - R).max() <= 1e-14
            if angle < math.pi - 1e-6:
                assert np.abs(ours - theirs).max() <= 1e-14


def test_log3_of_random_rotations_with_rounding(rng):
    for _ in range(500):
        R = pin.exp3(rng.uniform(0, math.pi) * random_axis(rng))
        R = R + rng.normal(scale=1e-15, size=(3, 3))  # off SO(3) by a rounding
        assert np.abs(pin.exp3(rotations.log3(R)) - R).max() <= 1e-14


def test_pose_error_is_pinocchios_log6_free_form(rng):
    for _ in range(100):
        target = pin.SE3.Random()
        current = pin.SE3.Random()
        ours = rotations.pose_error(target.rotation, target.translation, current.rotation,
                                    current.translation)
        expected = np.concatenate([target.translation - current.translation,
                                   pin.log3(target.rotation @ current.rotation.T)])
        assert np.abs(ours - expected).max() <= 1e-10
