"""hqp's hard limits (solver.limits): the distance dampers' rows against finite differences of
coal's distances, the merged constraint set and its active records, and the joint speed box
against the position, velocity, braking and acceleration limits it must keep (direct
checks over many random states)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest

from conftest import (
    build,
    close_arm_configurations,
    coal_distance,
    random_positions,
    two_ur5_workcell_dict,
)
from solver.clearance import Clearance, obstacle_body
from solver.limits import (
    ActiveBound,
    Constraints,
    DistanceDampers,
    Inequalities,
    JointBounds,
    JointSpeedBounds,
)
from solver.step import Nearby, StepState

DISTANCE_STEP = 1e-5  # rad; coal's capsule and sphere distances are exact to ~1e-12
ATOL = 1e-6
WITHIN = 0.5  # m: nearby pairs well beyond the dampers' range


@pytest.fixture(scope="module")
def workcell():
    cell = two_ur5_workcell_dict()
    for robot in cell["robots"]:
        robot["collision"] = "capsules"  # these tests hold rows to the capsule model's distances
    return build(cell)


def workcell_speed_bounds(workcell) -> JointSpeedBounds:
    """The workcell's own position, velocity and acceleration limits as speed bounds."""
    return JointSpeedBounds(workcell.lower, workcell.upper, workcell.velocity_limit,
                            workcell.acceleration_limit, workcell.joint_names)

def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def state_at(workcell, q, clearance: Clearance, velocity=None) -> StepState:
    return StepState(
        workcell,
        q,
        np.zeros(workcell.dof) if velocity is None else velocity,
        lambda: Nearby(*clearance.evaluate(within=WITHIN)),
        [b.joint_id for b in clearance.links],
    )


def distance_gradient(workcell, body_a, body_b, q) -> np.ndarray:
    """d distance / dq by central differences of coal's distance."""
    gradient = np.empty(q.size)
    for k in range(q.size):
        e = np.zeros_like(q)
        e[k] = DISTANCE_STEP
        plus = coal_distance(workcell, body_a, body_b, q + e)
        minus = coal_distance(workcell, body_a, body_b, q - e)
        gradient[k] = (plus - minus) / (2 * DISTANCE_STEP)
    return gradient


def segment(workcell, body):
    M = workcell.data.oMi[body.joint_id] * body.local
    half = M.rotation[:, 2] * body.half_length
    return M.translation - half, M.translation + half


def spheres_beside_links(workcell, q, rng, gaps) -> list:
    """One 5 cm sphere per gap, beside a distinct random non-hand link at q, that far from it."""
    pin.forwardKinematics(workcell.model, workcell.data, q)
    bare = Clearance(workcell, [])
    candidates = [i for i, b in enumerate(bare.links) if not b.hand and b.half_length > 0.04]
    bodies = []
    for link, gap in zip(rng.choice(candidates, len(gaps), replace=False), gaps):
        a, b = segment(workcell, bare.links[link])
        side = rng.normal(size=3)
        side = _unit(side - (side @ _unit(b - a)) * _unit(b - a))
        center = a + rng.uniform(0.3, 0.7) * (b - a) + side * (bare.links[link].radius + 0.05 + gap)
        bodies.append(obstacle_body("sphere", {"center": center, "radius": 0.05}))
    return bodies


# --- (a) distance dampers ------------------------------------------------------------------


def test_obstacle_dampers_are_minus_the_distance_rate_and_skip_pairs_out_of_range(workcell, rng):
    """Per link-obstacle pair with gap d - d_s below the influence: a row G with G qdot the
    minus the distance's rate (G = -grad d by FD of coal), h = speed gap / influence, named
    '<robot>/<link> – obstacle k'; pairs nearby but farther give no row (they are there to
    skip)."""
    skipped = checked = 0
    while checked < 4:
        q = random_positions(workcell, rng)
        clearance = Clearance(workcell, spheres_beside_links(workcell, q, rng, [0.02, 0.06, 0.2]))
        names = tuple(body.name for body in clearance.links)
        dampers = DistanceDampers(obstacles=True, body_names=names)
        state = state_at(workcell, q, clearance)
        part = dampers.constraint(state, 0.01)
        hits = state.nearby.obstacles
        if min(h.distance for h in hits) < 0.005:
            continue  # a sphere touches some link: not a smooth distance
        checked += 1
        G, h, sources = part.G.copy(), part.h.copy(), list(part.sources)
        rows = [x for x in hits if x.distance - dampers.obstacle_safety < dampers.influence]
        skipped += len(hits) - len(rows)
        assert [str(s) for s in sources] == [f"{names[x.a]} – obstacle {x.b}" for x in rows]
        assert all(s.kind == "distance" for s in sources)
        for row, bound, hit in zip(G, h, rows):
            body, obstacle = clearance.links[hit.a], clearance.obstacles[hit.b]
            gradient = distance_gradient(workcell, body, obstacle, q)
            np.testing.assert_allclose(row, -gradient, rtol=0, atol=ATOL)
            gap = coal_distance(workcell, body, obstacle, q) - dampers.obstacle_safety
            assert bound == pytest.approx(dampers.speed * gap / dampers.influence, abs=1e-12)
    assert skipped > 0


@pytest.mark.parametrize("safety", [0.0, 0.03])
def test_arm_dampers_are_minus_the_distance_rate(workcell, rng, safety):
    """Per arm pair with gap d - d_s below the influence: G = -grad d (FD of coal's distance
    between the two bodies), h = speed gap / influence, named '<robot>/<link> – <robot>/<link>';
    farther pairs nearby give no row; without `obstacles` no obstacle rows even with spheres
    near."""
    bare = Clearance(workcell, [])
    names = tuple(body.name for body in bare.links)
    dampers = DistanceDampers(arms=True, arm_safety=safety, body_names=names)
    skipped = 0
    for q in close_arm_configurations(workcell, rng, 3, high=max(dampers.proximity_ranges)):
        state = state_at(workcell, q, bare)
        part = dampers.constraint(state, 0.01)
        G, h = part.G.copy(), part.h.copy()
        hits = state.nearby.arms
        rows = [x for x in hits if x.distance - safety < dampers.influence]
        skipped += len(hits) - len(rows)
        assert [str(s) for s in part.sources] == [f"{names[x.a]} – {names[x.b]}" for x in rows]
        assert all(s.source.startswith("left/") and " – right/" in s.source for s in part.sources)
        for row, bound, hit in zip(G, h, rows):
            a, b = bare.links[hit.a], bare.links[hit.b]
            assert (a.arm, b.arm) == (0, 1)
            np.testing.assert_allclose(row, -distance_gradient(workcell, a, b, q), atol=ATOL)
            gap = coal_distance(workcell, a, b, q) - safety
            assert bound == pytest.approx(dampers.speed * gap / dampers.influence, abs=1e-12)
    assert skipped > 0
    q = close_arm_configurations(workcell, rng, 1, high=max(dampers.proximity_ranges))[0]
    with_spheres = Clearance(workcell, spheres_beside_links(workcell, q, rng, [0.02]))
    part = dampers.constraint(state_at(workcell, q, with_spheres), 0.01)
    assert part.sources and all(" – obstacle" not in s.source for s in part.sources)


def test_dampers_ask_nothing_out_of_range_and_have_the_documented_range(workcell):
    """Both arms upright, far apart, no obstacles: no rows; the range dampers ask the planner
    for is max(d_s) + influence over what they keep (0 without either)."""
    q = np.array([0.0, -math.pi / 2, 0.0, -math.pi / 2, 0.0, 0.0] * 2)
    state = state_at(workcell, q, Clearance(workcell, []))
    assert DistanceDampers(obstacles=True, arms=True).constraint(state, 0.01) is None
    assert DistanceDampers(obstacles=True).proximity_ranges == (pytest.approx(0.105), -math.inf, -math.inf)
    assert DistanceDampers(arms=True, arm_safety=0.03).proximity_ranges == (-math.inf, pytest.approx(0.13), -math.inf)
    assert DistanceDampers(selves=True, self_safety=0.01).proximity_ranges == (-math.inf, -math.inf, pytest.approx(0.06))
    assert DistanceDampers().proximity_ranges == (-math.inf,) * 3


def test_obstacle_damper_is_minus_the_distance_rate_when_overlapping(workcell):
    """A sphere overlapping the middle of a link by 1 cm: the damper row is still -grad d."""
    q = np.array([0.0, -1.5, 1.5, -1.5, -1.5, 0.0] * 2)
    pin.forwardKinematics(workcell.model, workcell.data, q)
    bare = Clearance(workcell, [])
    a, b = segment(workcell, bare.links[2])
    side = _unit(np.cross(b - a, [0.0, 0.0, 1.0]))
    center = (a + b) / 2 + side * (bare.links[2].radius + 0.05 - 0.01)
    clearance = Clearance(workcell, [obstacle_body("sphere", {"center": center, "radius": 0.05})])
    part = DistanceDampers(obstacles=True).constraint(state_at(workcell, q, clearance), 0.01)
    row = part.G[[str(s) for s in part.sources].index("link 2 – obstacle 0")].copy()
    gradient = distance_gradient(workcell, clearance.links[2], clearance.obstacles[0], q)
    assert coal_distance(workcell, clearance.links[2], clearance.obstacles[0], q) < 0
    np.testing.assert_allclose(row, -gradient, atol=ATOL)


# --- (b) the merged set and its active records ---------------------------------------------


def _joint_bounds(n: int, rng) -> JointBounds:
    upper = rng.uniform(0.5, 1.0, n)
    kinds = np.zeros(n, np.int8)
    return JointBounds(-upper, upper, kinds, kinds, [f"j{i}" for i in range(n)], upper, upper)


def test_constraints_of_merges_one_joint_box_with_the_inequalities_in_order(rng):
    """Constraints.of: the box is the JointBounds' own; G, h and the row sources are the
    non-empty Inequalities stacked in the order given (None and empty parts skipped)."""
    n = 5
    joints = _joint_bounds(n, rng)
    first = Inequalities(
        rng.normal(size=(2, n)),
        rng.normal(size=2),
        [ActiveBound("a0", "distance"), ActiveBound("a1", "distance")],
    )
    empty = Inequalities(np.zeros((0, n)), np.zeros(0), [])
    second = Inequalities(
        rng.normal(size=(1, n)), rng.normal(size=1), [ActiveBound("b0", "distance")]
    )
    merged = Constraints.of([None, first, joints, empty, second])
    assert merged.joints is joints
    np.testing.assert_array_equal(merged.lower, joints.lower)
    np.testing.assert_array_equal(merged.upper, joints.upper)
    np.testing.assert_array_equal(merged.G, np.vstack([first.G, second.G]))
    np.testing.assert_array_equal(merged.h, np.concatenate([first.h, second.h]))
    assert [s.source for s in merged.row_sources] == ["a0", "a1", "b0"]
    alone = Constraints.of([joints, None, empty])
    assert alone.G.shape == (0, n) and alone.h.shape == (0,) and alone.row_sources == []


def test_active_reports_bounds_then_tight_rows(rng):
    """active(): the joints named at upper, then at lower, then each row of G x <= h within
    tolerance (1 + |h|) of tight, found here from a point placed on rows 0 and 2 exactly and
    row 1 well inside (numpy's lstsq)."""
    n = 5
    joints = _joint_bounds(n, rng)
    sources = [ActiveBound(f"r{k}", "distance") for k in range(3)]
    G, h = rng.normal(size=(3, n)), np.array([1.0, 2.0, -3.0])
    merged = Constraints.of([joints, Inequalities(G, h, sources)])
    x = np.linalg.lstsq(G, h - [0.0, 0.5, 0.0], rcond=None)[0]
    active = merged.active(x, np.array([3]), np.array([0, 4]), 1e-9)
    assert [str(a) for a in active] == [
        "j3 velocity upper",
        "j0 velocity lower",
        "j4 velocity lower",
        "r0",
        "r2",
    ]
    assert (
        merged.active(x - 1e-3 * G[0] - 1e-3 * G[2], np.array([], int), np.array([], int), 1e-9)
        == []
    )


def test_active_records_read_as_the_diagnostics_name_them(workcell, rng):
    """On a real step: the left elbow 1 mrad below its upper limit is bounded by its position
    ('left/elbow_joint position upper'), a sphere 3 cm from link 3 by its damper
    ('<its body> – obstacle 0', by name); a gave-up level reads '<name> (solver gave up)'."""
    q = np.array([0.0, -1.5, math.pi - 1e-3, -1.5, -1.5, 0.0] * 2)
    pin.forwardKinematics(workcell.model, workcell.data, q)
    bare = Clearance(workcell, [])
    a, b = segment(workcell, bare.links[3])
    side = _unit(np.cross(b - a, rng.normal(size=3)))
    center = (a + b) / 2 + side * (bare.links[3].radius + 0.05 + 0.03)
    clearance = Clearance(workcell, [obstacle_body("sphere", {"center": center, "radius": 0.05})])
    state = state_at(workcell, q, clearance)
    speed = workcell_speed_bounds(workcell)
    names = tuple(body.name for body in clearance.links)
    dampers = DistanceDampers(obstacles=True, body_names=names)
    merged = Constraints.of([speed.constraint(state, 0.01), dampers.constraint(state, 0.01)])
    link = f"{names[3]} – obstacle 0"
    row = [str(s) for s in merged.row_sources].index(link)
    elbow = workcell.joint_names.index("left/elbow_joint")
    x = np.zeros(workcell.dof)
    x[elbow] = merged.upper[elbow]
    g = merged.G[row].copy()
    g[elbow] = 0.0  # the rest of x puts the damper's row exactly on its bound
    x += g * ((merged.h[row] - merged.G[row] @ x) / (g @ g))
    assert merged.G[row] @ x == pytest.approx(merged.h[row], abs=1e-12)
    names = [str(a) for a in merged.active(x, np.array([elbow]), np.array([], int), 1e-9)]
    assert names[0] == "left/elbow_joint position upper"
    assert link in names[1:] and link.startswith("left/")
    assert str(ActiveBound("clearance_limits_posture", "gave_up")) == (
        "clearance_limits_posture (solver gave up)"
    )


# --- (c) the joint speed box ---------------------------------------------------------------


def test_speed_box_keeps_velocity_position_braking_and_acceleration_limits(workcell, rng):
    """JointSpeedBounds over many random states (joints anywhere in range or within 1e-6 ..
    0.5 rad of a limit, the last step's velocity up to 1.5x the limit, dt 1 .. 50 ms): the box
    is never wider than the velocity limit, lower <= upper, q + dt qdot stays within the
    position limits at both ends; where the box is not collapsed onto one safe value, it
    also stops within the limit at the acceleration limit (q + dt v + v^2 / 2a) and keeps
    |qdot - last| <= a dt."""
    n = workcell.dof
    v_max = workcell.velocity_limit * rng.uniform(0.2, 1.0, n)
    a_max = workcell.acceleration_limit * rng.uniform(0.2, 1.0, n)
    speed = JointSpeedBounds(workcell.lower, workcell.upper, v_max, a_max, workcell.joint_names)
    lo_pos, up_pos = workcell.lower, workcell.upper
    tol = 1e-12
    collapsed = free = 0
    for _ in range(400):
        room = np.exp(rng.uniform(math.log(1e-6), math.log(0.5), n))
        q = np.where(rng.random(n) < 0.5, up_pos - room, lo_pos + room)
        q = np.where(rng.random(n) < 0.3, random_positions(workcell, rng), q)
        last = rng.uniform(-1.5, 1.5, n) * v_max
        dt = rng.uniform(0.001, 0.05)
        box = speed.constraint(SimpleNamespace(q=q, velocity=last), dt)
        lower, upper = box.lower, box.upper
        assert np.all(lower <= upper)
        assert np.all(upper <= v_max + tol) and np.all(lower >= -v_max - tol)
        assert np.all(q + dt * upper <= up_pos + tol) and np.all(q + dt * lower >= lo_pos - tol)
        stuck = lower == upper
        collapsed += int(stuck.sum())
        ok = ~stuck
        free += int(ok.sum())
        up, down = np.maximum(upper, 0.0), np.maximum(-lower, 0.0)
        stop_up = q + dt * up + up**2 / (2 * a_max)
        stop_down = q - dt * down - down**2 / (2 * a_max)
        assert np.all(stop_up[ok] <= up_pos[ok] + 1e-9)
        assert np.all(stop_down[ok] >= lo_pos[ok] - 1e-9)
        assert np.all(upper[ok] <= last[ok] + a_max[ok] * dt + tol)
        assert np.all(lower[ok] >= last[ok] - a_max[ok] * dt - tol)
    assert collapsed > 0 and free > 0


def test_speed_box_from_a_real_state_reads_its_velocity_and_names(workcell, rng):
    """Through a StepState: the box uses the state's q and last velocity (a joint moving at
    its limit towards a limit 1 mrad away gets a box that still respects that limit) and
    carries the joint names and the speed limits."""
    q = random_positions(workcell, rng) * 0.5
    q[2] = workcell.upper[2] - 1e-3
    last = np.zeros(workcell.dof)
    last[2] = workcell.velocity_limit[2]
    speed = workcell_speed_bounds(workcell)
    box = speed.constraint(state_at(workcell, q, Clearance(workcell, []), last), 0.01)
    assert box.joint_names == workcell.joint_names
    np.testing.assert_array_equal(box.velocity, workcell.velocity_limit)
    assert q[2] + 0.01 * box.upper[2] <= workcell.upper[2] + 1e-12
    assert box.lower[2] <= box.upper[2]
