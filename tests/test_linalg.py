"""Pseudo-inverse and null-space projector from one SVD, at regular and singular
configurations."""

from __future__ import annotations

import math

import numpy as np

from conftest import build, pose, random_positions, robot, two_ur5_workcell_dict
from solver.jacobians import KinematicState
from solver.linalg import damped_pseudo_inverse, pseudo_inverse


def outstretched_pair():
    """Two UR5s facing each other, 2 m apart, both stretched out at q = 0: the relative
    Jacobian loses a rank there."""
    wc = build({"robots": [robot("a", {"catalog": "ur5"}), robot("b", {"catalog": "ur5"}, pose(x=2.0, rz=math.pi))]})
    return wc, KinematicState(wc, np.zeros(12)).relative_jacobian()


def check_projector(J: np.ndarray, P: np.ndarray, rank: int) -> None:
    assert np.abs(J @ P).max() <= 1e-10
    assert np.abs(P @ P - P).max() <= 1e-10
    assert np.abs(P - P.T).max() <= 1e-12
    assert math.isclose(np.trace(P), J.shape[1] - rank, abs_tol=1e-9)


def test_projector_on_random_configurations(rng):
    wc = build(two_ur5_workcell_dict())
    for _ in range(20):
        J = KinematicState(wc, random_positions(wc, rng)).relative_jacobian()
        result = pseudo_inverse(J)
        assert result.rank == 6
        check_projector(J, result.projector, 6)
        assert np.abs(J @ result.pinv - np.eye(6)).max() <= 1e-9  # full row rank: J J^+ = I
        assert np.allclose(result.pinv, np.linalg.pinv(J), atol=1e-10)


def test_rank_drop_at_outstretched_configuration():
    _, J = outstretched_pair()
    s = np.linalg.svd(J, compute_uv=False)
    assert s[-1] < 1e-10 * s[0]  # the configuration really is singular
    result = pseudo_inverse(J)
    assert result.rank == 5
    assert np.all(np.isfinite(result.pinv)) and np.all(np.isfinite(result.projector))
    check_projector(J, result.projector, 5)
    # Moore-Penrose conditions hold on the truncated inverse.
    assert np.abs(J @ result.pinv @ J - J).max() <= 1e-9
    assert np.abs(result.pinv @ J @ result.pinv - result.pinv).max() <= 1e-9
    assert np.abs(result.pinv).max() < 10.0  # no blow-up through the lost direction


def test_damped_inverse_stays_bounded_near_a_singularity():
    wc, _ = outstretched_pair()
    near = np.zeros(12)
    near[2] = 1e-4  # a hair away from straight: tiny singular value, huge plain inverse
    J = KinematicState(wc, near).relative_jacobian()
    plain = pseudo_inverse(J, rank_tolerance=1e-14)
    damped = damped_pseudo_inverse(J, max_damping=0.05)
    assert np.linalg.norm(plain.pinv, 2) > 1e3
    assert np.linalg.norm(damped.pinv, 2) <= 1.0 / (2 * 0.05) + 1e-9  # s / (s^2 + l^2) <= 1 / 2l
    assert np.all(np.isfinite(damped.pinv))
    check_projector(J, damped.projector, damped.rank)


def test_damped_inverse_is_exact_away_from_singularities(rng):
    wc = build(two_ur5_workcell_dict())
    regular = []
    for _ in range(50):
        J = KinematicState(wc, random_positions(wc, rng)).relative_jacobian()
        if np.linalg.svd(J, compute_uv=False)[-1] > 0.05:
            regular.append(J)
    assert len(regular) >= 10
    for J in regular:
        assert np.allclose(damped_pseudo_inverse(J).pinv, pseudo_inverse(J).pinv, atol=1e-12)


def test_a_composite_with_more_rows_than_rank_is_not_damped_far_from_singularities(rng):
    # J_C P_JR: many criterion rows, rank at most N - 6; no singular value of its rank is
    # small, so the inverse is the exact one (no direction shrinks by s / (s^2 + l^2)).
    wc = build(two_ur5_workcell_dict())
    J_R = KinematicState(wc, random_positions(wc, rng)).relative_jacobian()
    P = pseudo_inverse(J_R).projector
    J_C = np.vstack([np.eye(12), rng.normal(size=(3, 12))])  # posture rows and three more
    composite = J_C @ P
    s = np.linalg.svd(composite, compute_uv=False)
    assert s[5] > 0.5 and s[6] < 1e-12  # rank 6 of 15 rows, well conditioned within it
    assert np.allclose(damped_pseudo_inverse(composite).pinv, np.linalg.pinv(composite, rcond=1e-8), atol=1e-10)


def test_each_factorisation_gives_numpys_pseudo_inverse_and_bases(rng):
    # Cholesky (no null space asked), QR (asked), and tall matrices: Moore-Penrose through
    # numpy's SVD, orthonormal row- and null-space bases that split R^n between them.
    wc = build(two_ur5_workcell_dict())
    checked = 0
    for _ in range(30):
        J = KinematicState(wc, random_positions(wc, rng)).relative_jacobian()
        if np.linalg.svd(J, compute_uv=False)[-1] <= 0.05:
            continue
        checked += 1
        for wanted in (False, True):
            result = damped_pseudo_inverse(J, null_space=wanted)
            assert result.rank == 6
            assert np.allclose(result.pinv, np.linalg.pinv(J), atol=1e-11)
            V = result.row_space
            assert np.abs(V @ V.T - np.eye(6)).max() <= 1e-12
            assert np.abs(J - J @ V.T @ V).max() <= 1e-12  # V spans J's rows
            check_projector(J, result.projector, 6)
            x = rng.normal(size=12)
            assert np.allclose(result.project(x), result.projector @ x, atol=1e-13)
        N = damped_pseudo_inverse(J, null_space=True).null_space
        assert N.shape == (12, 6)
        assert np.abs(N.T @ N - np.eye(6)).max() <= 1e-12 and np.abs(J @ N).max() <= 1e-12
        tall = np.vstack([J.T, rng.normal(size=(3, 6))])  # 15 x 6, full column rank
        assert np.allclose(damped_pseudo_inverse(tall).pinv, np.linalg.pinv(tall), atol=1e-11)
    assert checked >= 10


def test_composite_through_the_null_space_basis_is_the_composites_pseudo_inverse(rng):
    # The self-motion's (J_C P_JR)^+ taken as N (J_C N)^+ with P_JR = N N^T (resolve).
    wc = build(two_ur5_workcell_dict())
    J_R = KinematicState(wc, random_positions(wc, rng)).relative_jacobian()
    N = damped_pseudo_inverse(J_R, null_space=True).null_space
    P = pseudo_inverse(J_R).projector
    for J_C in (np.eye(12)[[0, 4, 7]], np.vstack([np.eye(12), rng.normal(size=(3, 12))])):
        via_basis = N @ damped_pseudo_inverse(J_C @ N).pinv
        assert np.allclose(via_basis, np.linalg.pinv(J_C @ P, rcond=1e-8), atol=1e-10)


def test_a_rank_deficient_matrix_falls_back_to_the_svd():
    _, J = outstretched_pair()
    for wanted in (False, True):
        result = damped_pseudo_inverse(J, null_space=wanted)
        assert result.rank == 5
        check_projector(J, result.projector, 5)
        assert np.abs(J @ result.null_space).max() <= 1e-10
        assert result.null_space.shape == (12, 7)


def test_no_rows_or_no_columns_give_numpys_empty_pseudo_inverse():
    # A self-motion composite through an empty null space (a 5-joint cell under J_R's six
    # rows) is J_C N with no columns: nothing to invert, nothing to move.
    for shape in [(0, 4), (3, 0), (0, 0)]:
        J = np.zeros(shape)
        result = damped_pseudo_inverse(J, null_space=True)
        assert result.pinv.shape == np.linalg.pinv(J).shape and result.rank == 0
        assert result.null_space.shape == (shape[1], shape[1])
