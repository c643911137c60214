"""Reference relative motions: handedness, timing, and feed-forward twists that are the
time derivatives of the reference poses (the quantities J_R maps joint rates to)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from solver.sequence import MoveReference, ScrewReference, TimeLaw


def finite_difference_twist(reference, tau: float, h: float = 1e-6) -> np.ndarray:
    plus, _ = reference.at(tau + h)
    minus, _ = reference.at(tau - h)
    v = (plus.translation - minus.translation) / (2 * h)
    w = pin.log3(plus.rotation @ minus.rotation.T) / (2 * h)
    return np.concatenate([v, w])


def test_screw_is_right_handed_and_advances_its_pitch():
    start = pin.SE3(np.eye(3), np.array([0.1, 0.0, 0.0]))
    quarter = ScrewReference(start, np.array([0.0, 0.0, 1.0]), np.zeros(3), pitch=0.01, turns=0.25, angular_speed=1.0, linear_speed=1.0)
    assert np.allclose(quarter.end.translation, [0.0, 0.1, 0.0025], atol=1e-12)  # x turns onto y
    assert np.allclose(quarter.end.rotation, pin.utils.rotate("z", math.pi / 2), atol=1e-12)
    left_hand = ScrewReference(start, np.array([0.0, 0.0, 1.0]), np.zeros(3), pitch=-0.01, turns=0.25, angular_speed=1.0, linear_speed=1.0)
    assert left_hand.end.translation[2] == pytest.approx(-0.0025)
    backwards = ScrewReference(start, np.array([0.0, 0.0, 1.0]), np.zeros(3), pitch=0.01, turns=-0.25, angular_speed=1.0, linear_speed=1.0)
    assert np.allclose(backwards.end.translation, [0.0, -0.1, -0.0025], atol=1e-12)


def test_screw_rate_respects_both_speed_caps():
    start = pin.SE3(np.eye(3), np.array([0.2, 0.0, 0.0]))
    screw = ScrewReference(start, np.array([0.0, 0.0, 1.0]), np.zeros(3), 0.0015, 2.0, angular_speed=1.0, linear_speed=0.1)
    assert abs(screw.rate) == pytest.approx(0.1 / math.hypot(0.2, 0.0015 / (2 * math.pi)))
    assert np.linalg.norm(screw.at(screw.duration / 2)[1][3:]) == pytest.approx(abs(screw.rate))  # thread rate kept
    for tau in np.linspace(0.01, screw.duration - 0.01, 7):
        v = screw.at(tau)[1][:3]
        assert np.linalg.norm(v) <= 0.1 + 1e-12


def test_move_pieces_are_timed_by_the_slower_speed():
    start = pin.SE3.Identity()
    waypoints = [pin.SE3(np.eye(3), np.array([0.2, 0.0, 0.0])), pin.SE3(pin.utils.rotate("x", 1.0), np.array([0.2, 0.01, 0.0]))]
    move = MoveReference(start, waypoints, linear_speed=0.1, angular_speed=0.5, min_duration=0.01)
    # 2 s at cruise, plus the 0.2 s that speeding up and slowing down at 5 cruise-speeds/s cost.
    assert [p.duration for p in move.legs] == pytest.approx([2.2, 2.2])
    middle, _ = move.at(2.2 + 1.1)
    assert np.allclose(middle.translation, [0.2, 0.005, 0.0])
    assert np.allclose(middle.rotation, pin.utils.rotate("x", 0.5))
    assert move.next_break(0.5) == pytest.approx(2.2) and move.next_break(2.2) == pytest.approx(4.4)
    assert np.linalg.norm(move.at(1.1)[1][:3]) == pytest.approx(0.1)  # cruise at linear_speed
    assert not move.at(0.0)[1].any() and not move.at(2.2 - 1e-12)[1][:3].round(9).any()  # at rest at waypoints


@pytest.mark.parametrize("length", [0.05, 3.0])
def test_time_law_starts_and_ends_at_rest_with_bounded_rate(length):
    law = TimeLaw(length, acceleration=5.0)
    times = np.linspace(0.0, law.duration, 2001)
    u, rate = np.array([law.at(t) for t in times]).T
    assert u[0] == 0.0 and u[-1] == pytest.approx(length) and rate[0] == 0.0 and rate[-1] == pytest.approx(0.0, abs=1e-12)
    assert rate.max() <= 1.0 + 1e-12 and np.all(np.diff(u) >= 0)
    assert np.allclose(np.gradient(u, times), rate, atol=5e-3)  # rate is the derivative of u
    assert np.abs(np.diff(rate) / np.diff(times)).max() <= 5.0 + 1e-6


@pytest.mark.parametrize("kind", ["move", "screw"])
def test_feedforward_twist_is_the_derivative_of_the_reference(kind):
    start = pin.SE3(pin.rpy.rpyToMatrix(0.3, -0.2, 0.9), np.array([0.05, -0.02, 0.25]))
    if kind == "move":
        goal = pin.SE3(pin.rpy.rpyToMatrix(-0.4, 0.5, 0.1), np.array([0.1, 0.08, 0.2]))
        reference = MoveReference(start, [goal], 0.1, 0.5, 0.01)
    else:
        axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
        reference = ScrewReference(start, axis, np.array([0.01, 0.02, 0.0]), 0.004, 1.5, 1.0, 0.2)
    for tau in np.linspace(0.1, reference.duration - 0.1, 5):
        assert np.allclose(reference.at(tau)[1], finite_difference_twist(reference, tau), atol=1e-7)
