"""solver.clearance against brute force: every link-obstacle and arm pair distance asked of
coal directly, on the bodies' world placements, in random configurations of two UR5s with
spheres, capsules and boxes placed near the arms; and against closed-form capsule
distances from the workcell's own link segments."""

from __future__ import annotations

import math
from functools import partial

import coal
import numpy as np
import pinocchio as pin
import pytest

from conftest import build, random_positions, two_ur5_workcell_dict
from solver.clearance import Clearance, obstacle_body

CONFIGURATIONS = 6
WITHIN = (0.0, 0.05, 0.2, math.inf)


@pytest.fixture(scope="module")
def workcell():
    cell = two_ur5_workcell_dict()
    for robot in cell["robots"]:
        robot["collision"] = "capsules"  # these tests hold the capsule model to closed forms
    return build(cell)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _orthogonal_unit(axis: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return _unit(v - (v @ axis) * axis)


def link_segments(workcell) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """World end points and radius of every link capsule, then of each arm's gripper
    (flange to held part), from the workcell's capsules and frames, not from the bodies."""
    model, data = workcell.model, workcell.data
    out = [
        (data.oMi[c.joint_id].act(c.a), data.oMi[c.joint_id].act(c.b), c.radius)
        for c in workcell.capsules
    ]
    for arm, tool in zip(workcell.arms, workcell.tool_frame_ids):
        flange = model.getFrameId(f"{arm.name}/flange")
        out.append(
            (
                pin.updateFramePlacement(model, data, flange).translation.copy(),
                pin.updateFramePlacement(model, data, tool).translation.copy(),
                arm.link_radius[-1],
            )
        )
    return out


def nearby_obstacles(workcell, rng: np.random.Generator) -> tuple[list, list]:
    """A sphere, a capsule and a box, each beside a random link at a gap from -3 cm (overlap)
    to 25 cm; with their (a, b, radius) segments (None for the box)."""
    segments = link_segments(workcell)
    bodies, shapes = [], []
    for kind, link in zip(("sphere", "capsule", "box"), rng.choice(len(segments), 3, False)):
        a, b, radius = segments[link]
        axis = _unit(b - a) if np.linalg.norm(b - a) > 1e-9 else np.array([0.0, 0.0, 1.0])
        side = _orthogonal_unit(axis, rng)
        gap = rng.uniform(-0.03, 0.25)
        size = rng.uniform(0.03, 0.08)
        center = a + rng.uniform(0.2, 0.8) * (b - a) + side * (radius + size + gap)
        if kind == "sphere":
            bodies.append(obstacle_body("sphere", {"center": center, "radius": size}))
            shapes.append((center, center, size))
        elif kind == "capsule":
            half = _orthogonal_unit(side, rng) * rng.uniform(0.05, 0.15)
            ends = center - half, center + half
            bodies.append(obstacle_body("capsule", {"a": ends[0], "b": ends[1], "radius": size}))
            shapes.append((ends[0], ends[1], size))
        else:
            rotation = pin.exp3(rng.normal(size=3))
            box = {"pose": pin.SE3(rotation, center), "size": rng.uniform(0.04, 0.2, size=3)}
            bodies.append(obstacle_body("box", box))
            shapes.append(None)
    return bodies, shapes


def forward_kinematics(workcell, q: np.ndarray) -> None:
    """Fill data.oMi as the planner's kinematic state does (pinocchio's joint Jacobians pass)."""
    pin.computeJointJacobians(workcell.model, workcell.data, q)


def scenes(workcell, rng: np.random.Generator):
    """(clearance, obstacle segments) after forward kinematics at random configurations."""
    for _ in range(CONFIGURATIONS):
        forward_kinematics(workcell, random_positions(workcell, rng))
        obstacles, shapes = nearby_obstacles(workcell, rng)
        yield Clearance(workcell, obstacles), shapes


def _coal_distance(body_a, placement_a: pin.SE3, body_b, placement_b: pin.SE3):
    result = coal.DistanceResult()
    coal.distance(
        body_a.shape,
        coal.Transform3s(placement_a.rotation, placement_a.translation),
        body_b.shape,
        coal.Transform3s(placement_b.rotation, placement_b.translation),
        coal.DistanceRequest(),
        result,
    )
    return result.min_distance, result.getNearestPoint1().copy(), result.getNearestPoint2().copy()


def brute_force(workcell, clearance: Clearance) -> tuple[dict, dict]:
    """{(link, obstacle): (d, point_a, point_b)} and {(link, link): ...} over every pair."""
    placements = [workcell.data.oMi[b.joint_id] * b.local for b in clearance.links]
    obstacles = {
        (i, k): _coal_distance(link, placements[i], obstacle, obstacle.local)
        for i, link in enumerate(clearance.links)
        for k, obstacle in enumerate(clearance.obstacles)
    }
    arms = {
        (int(i), int(j)): _coal_distance(
            clearance.links[i], placements[i], clearance.links[j], placements[j]
        )
        for i, j in clearance.arm_pairs
    }
    return obstacles, arms


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = 0.0 if ab @ ab < 1e-18 else float(np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))


def segment_distance(a0, a1, b0, b1) -> float:
    """Closest distance of two segments: the interior stationary point if it lies inside,
    else the best end point against the other segment."""
    candidates = [
        point_segment_distance(a0, b0, b1),
        point_segment_distance(a1, b0, b1),
        point_segment_distance(b0, a0, a1),
        point_segment_distance(b1, a0, a1),
    ]
    u, v, w = a1 - a0, b1 - b0, a0 - b0
    system = np.array([[u @ u, -(u @ v)], [u @ v, -(v @ v)]])
    if abs(np.linalg.det(system)) > 1e-12:
        s, t = np.linalg.solve(system, [-(u @ w), -(v @ w)])
        if 0.0 <= s <= 1.0 and 0.0 <= t <= 1.0:
            candidates.append(float(np.linalg.norm(a0 + s * u - b0 - t * v)))
    return min(candidates)


def _proximities(hits) -> dict:
    return {(h.a, h.b): h for h in hits}


def test_bodies_sit_on_the_workcell_link_segments_and_grippers(workcell, rng):
    """Each link body is a capsule on its link's segment (the gripper on flange to held
    part), with the link's radius; hand bodies are those on each arm's last joint; arm pairs
    are every arm-1 body against every arm-2 body except hand against hand."""
    clearance, _ = next(scenes(workcell, rng))
    segments = link_segments(workcell)
    assert len(clearance.links) == len(segments) == len(workcell.capsules) + 2
    for body, (a, b, radius) in zip(clearance.links, segments):
        placement = workcell.data.oMi[body.joint_id] * body.local
        ends = [placement.act(np.array([0.0, 0.0, s * body.half_length])) for s in (-1, 1)]
        np.testing.assert_allclose(ends, [a, b], atol=1e-9)
        assert body.radius == radius
        assert body.hand == (body.joint_id in (ids[-1] for ids in workcell.arm_joint_ids))
    hands = [body.hand for body in clearance.links]
    assert sum(hands) == 4  # per arm: the last link and the gripper
    expected = {
        (i, j)
        for i, a in enumerate(clearance.links)
        for j, b in enumerate(clearance.links)
        if a.arm == 0 and b.arm == 1 and not (a.hand and b.hand)
    }
    pairs = [(int(i), int(j)) for i, j in clearance.arm_pairs]
    assert len(pairs) == len(set(pairs)) and set(pairs) == expected
    assert len(expected) == 7 * 7 - 2 * 2


def test_evaluate_returns_exactly_the_pairs_brute_force_puts_within(workcell, rng):
    """For each `within`, evaluate's obstacle and arm proximities are the pairs whose
    brute-force coal distance is below it, with that distance and those closest points."""
    in_between = 0
    for clearance, _ in scenes(workcell, rng):
        obstacle_truth, arm_truth = brute_force(workcell, clearance)
        for within in WITHIN:
            obstacle_hits, arm_hits, _ = clearance.evaluate(within=within)
            for hits, truth in ((obstacle_hits, obstacle_truth), (arm_hits, arm_truth)):
                found = _proximities(hits)
                assert len(found) == len(hits)
                expected = {pair for pair, (d, _, _) in truth.items() if d < within}
                assert set(found) == expected, within
                for pair, hit in found.items():
                    d, point_a, point_b = truth[pair]
                    assert hit.distance == pytest.approx(d, abs=1e-9)
                    np.testing.assert_allclose(hit.point_a, point_a, atol=1e-9)
                    np.testing.assert_allclose(hit.point_b, point_b, atol=1e-9)
                in_between += 0 < len(expected) < len(truth)
    assert in_between >= CONFIGURATIONS  # the within sets were neither all pairs nor none


def test_evaluate_matches_closed_form_capsule_and_sphere_distances(workcell, rng):
    """Distances from evaluate equal segment-to-segment distance less both radii, from the
    workcell's link segments and the obstacles' given centres and ends (boxes aside)."""
    overlaps = 0
    for clearance, shapes in scenes(workcell, rng):
        segments = link_segments(workcell)
        obstacle_hits, arm_hits, _ = clearance.evaluate()
        for hit in obstacle_hits:
            if shapes[hit.b] is None:
                continue
            a0, a1, ra = segments[hit.a]
            b0, b1, rb = shapes[hit.b]
            assert hit.distance == pytest.approx(
                segment_distance(a0, a1, b0, b1) - ra - rb, abs=1e-6
            )
            overlaps += hit.distance < 0
        for hit in arm_hits:
            (a0, a1, ra), (b0, b1, rb) = segments[hit.a], segments[hit.b]
            assert hit.distance == pytest.approx(
                segment_distance(a0, a1, b0, b1) - ra - rb, abs=1e-6
            )
    assert overlaps > 0


def test_normals_of_separated_pairs_are_unit_and_point_from_a_to_b(workcell, rng):
    """For pairs apart, the normal is the unit vector from point_a to point_b, the two points
    being `distance` apart."""
    checked = 0
    for clearance, _ in scenes(workcell, rng):
        obstacle_hits, arm_hits, _ = clearance.evaluate()
        for hit in obstacle_hits + arm_hits:
            assert np.linalg.norm(hit.normal) == pytest.approx(1.0, abs=1e-12)
            if hit.distance > 1e-6:
                gap = hit.point_b - hit.point_a
                assert np.linalg.norm(gap) == pytest.approx(hit.distance, abs=1e-9)
                np.testing.assert_allclose(hit.normal, gap / hit.distance, atol=1e-6)
                checked += 1
    assert checked > 0


@pytest.mark.parametrize(
    "gap",
    [0.02, -0.01],
)
def test_normal_points_from_the_link_towards_a_sphere_beside_it(workcell, gap):
    """A sphere beside the middle of a link, its centre off the link's axis along a known
    direction: the normal from link to sphere is that direction, whether the sphere is
    clear of the link or overlaps it."""
    forward_kinematics(workcell, np.array([0.0, -1.5, 1.5, -1.5, -1.5, 0.0] * 2))
    a, b, radius = link_segments(workcell)[1]
    side = _orthogonal_unit(_unit(b - a), np.random.default_rng(3))
    center = (a + b) / 2 + side * (radius + 0.05 + gap)
    clearance = Clearance(workcell, [obstacle_body("sphere", {"center": center, "radius": 0.05})])
    hit = _proximities(clearance.evaluate()[0])[(1, 0)]
    assert hit.distance == pytest.approx(gap, abs=1e-9)
    np.testing.assert_allclose(hit.normal, side, atol=1e-6)


def test_minimum_distances_are_the_brute_force_minima(workcell, rng):
    """minimum_distances() is (min over link-obstacle pairs, min over arm pairs) of the
    brute-force distances; without obstacles the first is None."""
    for clearance, _ in scenes(workcell, rng):
        obstacle_truth, arm_truth = brute_force(workcell, clearance)
        obstacle, arm, _ = clearance.minimum_distances()
        assert obstacle == pytest.approx(min(d for d, _, _ in obstacle_truth.values()), abs=1e-9)
        assert arm == pytest.approx(min(d for d, _, _ in arm_truth.values()), abs=1e-9)
        bare_obstacle, bare_arm, _ = Clearance(workcell, []).minimum_distances()
        assert bare_obstacle is None
        assert bare_arm == pytest.approx(arm, abs=1e-9)


def test_bounding_sphere_bounds_never_exceed_the_true_distances(workcell, rng):
    """_bounds gives, per link-obstacle and per arm pair, at most the brute-force distance."""
    for clearance, _ in scenes(workcell, rng):
        obstacle_truth, arm_truth = brute_force(workcell, clearance)
        placements = [workcell.data.oMi[b.joint_id] * b.local for b in clearance.links]
        obstacle_bound, arm_bound, _ = clearance._bounds(np.array([M.translation for M in placements]))
        assert obstacle_bound.shape == (len(clearance.links), len(clearance.obstacles))
        for (i, k), (d, _, _) in obstacle_truth.items():
            assert obstacle_bound[i, k] <= d + 1e-9
        assert arm_bound.shape == (len(clearance.arm_pairs),)
        for index, pair in enumerate(clearance.arm_pairs):
            assert arm_bound[index] <= arm_truth[tuple(int(x) for x in pair)][0] + 1e-9


def test_culling_asks_coal_about_fewer_pairs_than_there_are(workcell, rng):
    """evaluate(inf) asks coal once per pair; a small `within` and minimum_distances() ask
    fewer times, for link-obstacle and for arm pairs alike (counted on the instance's
    _distance, split by whether body b is an obstacle)."""
    kinds = ("obstacle", "arm")
    asked = {(call, kind): 0 for call in ("small", "minimum") for kind in kinds}
    totals = dict.fromkeys(kinds, 0)
    for clearance, _ in scenes(workcell, rng):
        calls = []
        ask = clearance._distance

        def counted(body_a, tf_a, body_b, tf_b, ask=ask, calls=calls):
            calls.append("obstacle" if body_b.arm == -1 else "arm")
            return ask(body_a, tf_a, body_b, tf_b)

        clearance._distance = counted
        pairs = {
            "obstacle": len(clearance.links) * len(clearance.obstacles),
            "arm": len(clearance.arm_pairs),
        }
        clearance.evaluate(within=math.inf)
        assert {kind: calls.count(kind) for kind in kinds} == pairs
        for call, run in (
            ("small", partial(clearance.evaluate, within=0.05)),
            ("minimum", clearance.minimum_distances),
        ):
            calls.clear()
            run()
            for kind in kinds:
                assert calls.count(kind) < pairs[kind]
                asked[call, kind] += calls.count(kind)
        for kind in kinds:
            totals[kind] += pairs[kind]
    for (_, kind), count in asked.items():
        assert count < totals[kind] / 2


def test_nearby_skips_only_when_brute_force_finds_nothing_within(workcell, rng):
    """`nearby` looks away while the last bounds, less the bodies' possible motion, stay beyond
    `within`: along random joint-space walks (steps of up to 3 mrad per joint, a planner step's
    size), with and without obstacles near the arms, every step it skips is one where
    brute-force coal finds no pair within, every step it looks gives evaluate's answer, and it
    does skip."""
    within, skipped, looked = 0.17, 0, 0
    clearances = [clearance for clearance, _ in scenes(workcell, rng)]
    clearances += [Clearance(workcell, []) for _ in range(3)]
    for clearance in clearances:
        q = random_positions(workcell, rng)
        for _ in range(40):
            q = q + rng.uniform(-0.003, 0.003, q.size)
            forward_kinematics(workcell, q)
            obstacle_hits, arm_hits, _ = clearance.nearby(q, within)
            obstacles, arms = brute_force(workcell, clearance)
            truth_obstacles = {pair for pair, (d, _, _) in obstacles.items() if d < within}
            truth_arms = {pair for pair, (d, _, _) in arms.items() if d < within}
            if np.array_equal(clearance._last[1], q):  # it looked: exactly evaluate's answer
                looked += 1
                assert set(_proximities(obstacle_hits)) == truth_obstacles
                assert set(_proximities(arm_hits)) == truth_arms
            else:  # it skipped: nothing may be within
                skipped += 1
                assert not truth_obstacles and not truth_arms
    print(f'nearby: {skipped} steps skipped, {looked} looked')
    assert skipped > 0 and looked > 0
