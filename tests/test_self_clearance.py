"""Self-clearance (secondary.self_clearance): which pairs of one arm's bodies are measured
(solver.self_pairs), and an arm folded onto itself kept apart, against pinocchio's own model
and collision GeometryModel of example-robot-data's full UR5 URDF and meshes, with coal's
distance and collision tests on the returned samples."""

from __future__ import annotations

import copy

import coal
import numpy as np
import pinocchio as pin
import pytest
from conftest import UR5_URDF
from fastapi.testclient import TestClient
from in_process import ready_client
from planning import example, positions, run
from test_geometry import reference_geometry

import schemas
from service.app import app
from solver.clearance import Clearance, SelfCheck
from solver.convert import workcell_from_schema
from solver.plan import prepare, workcell_clearance
from solver.request_limits import PlanLimits
from solver.self_pairs import NEVER_MARGIN
from solver.verify import CheckedSegment, CommandedGoal, PathTolerance, Verifier

FOLD = "folded_arm_two_ur5"  # the left tool pulled to its own base: the wrist into the upper arm


class SelfReference:
    """One arm's bodies as pinocchio sees them: the URDF's collision objects placed by
    pinocchio's model of the full URDF, plus the flange-to-held-part capsule Tandem adds,
    named '<arm>/<link>' and '<arm>/gripper'. Pairs: every two objects whose parent joints
    are neither one joint nor parent and child (pinocchio's tree)."""

    def __init__(self, body: dict):
        self.model, geometry = reference_geometry(UR5_URDF)
        self.data = self.model.createData()
        model = self.model
        self.robots = body["workcell"]["robots"]
        workcell = workcell_from_schema(schemas.Workcell.model_validate(body["workcell"]))
        self.bases = [arm.base for arm in workcell.arms]
        self.objects = []  # (arm, name, parent joint, geometry, reference object index)
        for arm, robot in enumerate(self.robots):
            for index, g in enumerate(geometry.geometryObjects):
                link = model.frames[g.parentFrame].name
                self.objects.append((arm, f"{robot['name']}/{link}", g.parentJoint, g.geometry, index))
            radius = robot.get("link_radius", 0.05)
            length = robot["tool"]["position"]["z"]
            wrist_3 = model.getJointId("wrist_3_joint")
            self.objects.append((arm, f"{robot['name']}/gripper", wrist_3, coal.Capsule(radius, length), None))
        self.geometry = geometry
        self.pairs = [
            (i, j)
            for i, (arm_a, _, joint_a, _, _) in enumerate(self.objects)
            for j, (arm_b, _, joint_b, _, _) in enumerate(self.objects)
            if i < j and arm_a == arm_b and joint_a != joint_b
            and model.parents[joint_a] != joint_b and model.parents[joint_b] != joint_a
        ]

    def names(self, pair: tuple[int, int]) -> frozenset[str]:
        return frozenset((self.objects[pair[0]][1], self.objects[pair[1]][1]))

    def _placements(self, q: np.ndarray) -> list[pin.SE3]:
        model, data = self.model, self.data
        geometry_data = pin.GeometryData(self.geometry)
        tool0 = model.getFrameId("tool0")
        out = []
        for arm in range(2):
            reference_q = pin.neutral(model)
            for k in range(6):
                reference_q[model.joints[k + 1].idx_q] = q[6 * arm + k]
            pin.framesForwardKinematics(model, data, reference_q)
            pin.updateGeometryPlacements(model, data, self.geometry, geometry_data)
            root = self.bases[arm] * data.oMf[model.getFrameId("base_link")].inverse()
            for owner, _, _, _, index in self.objects:
                if owner != arm:
                    continue
                if index is None:  # the capsule along the tool's z from the flange, centred
                    length = self.robots[arm]["tool"]["position"]["z"]
                    out.append(root * data.oMf[tool0] * pin.SE3(np.eye(3), np.array([0.0, 0.0, length / 2])))
                else:
                    out.append(root * geometry_data.oMg[index])
        return out

    @staticmethod
    def _bounding_box(shape) -> tuple[object, pin.SE3]:
        """A mesh's box over its vertices in its own frame, and the box's centre (the mesh lies
        inside it, so distances between boxes bound those between meshes from below); a
        primitive is its own bound."""
        if not isinstance(shape, coal.BVHModelBase):
            return shape, pin.SE3.Identity()
        vertices = np.asarray(shape.vertices(), dtype=np.float64)
        low, high = vertices.min(axis=0), vertices.max(axis=0)
        return coal.Box(*(high - low)), pin.SE3(np.eye(3), (low + high) / 2)

    def measure(self, Q: np.ndarray, margin: float = 0.05) -> tuple[dict[frozenset[str], np.ndarray], np.ndarray]:
        """Per pair (by names), its distance at each row of Q (0 where meshes overlap: coal
        has no signed mesh distance), and per row whether any pair collides. A pair whose
        bounding boxes lie `margin` apart (so the meshes inside do too) reads inf; every 50th
        row measures those as well, to show it."""
        distances = {self.names(p): np.full(len(Q), np.inf) for p in self.pairs}
        colliding = np.zeros(len(Q), dtype=bool)
        boxes = [self._bounding_box(shape) for _, _, _, shape, _ in self.objects]
        request, collision = coal.DistanceRequest(), coal.CollisionRequest()
        for k, q in enumerate(Q):
            placed = self._placements(q)
            transforms = [coal.Transform3s(M.rotation, M.translation) for M in placed]
            box_transforms = [coal.Transform3s((M * centre).rotation, (M * centre).translation)
                              for M, (_, centre) in zip(placed, boxes)]
            for i, j in self.pairs:
                a, b = self.objects[i][3], self.objects[j][3]
                bound = coal.distance(boxes[i][0], box_transforms[i], boxes[j][0], box_transforms[j], request,
                                      coal.DistanceResult())
                if bound >= margin and k % 50:
                    continue
                distance = coal.distance(a, transforms[i], b, transforms[j], request, coal.DistanceResult())
                assert distance >= bound - 1e-6, (self.names((i, j)), distance, bound)
                if bound >= margin:
                    continue
                distances[self.names((i, j))][k] = distance
                if not colliding[k]:
                    colliding[k] = coal.collide(a, transforms[i], b, transforms[j], collision, coal.CollisionResult())
        return distances, colliding


def _fold(mode: str, self_clearance) -> dict:
    body = {**example(FOLD), "mode": mode}
    body["secondary"] = {**body["secondary"], "self_clearance": self_clearance}
    return body


def _measured_pairs(body: dict) -> set[frozenset[str]]:
    request = schemas.PlanRequest.model_validate(copy.deepcopy(body))
    workcell, q0 = prepare(request, PlanLimits())
    clearance = workcell_clearance(request, workcell, q0)
    return {frozenset((clearance.links[i].name, clearance.links[j].name)) for i, j in clearance.self_pairs}


def test_without_self_clearance_the_folded_arm_goes_through_itself():
    # The default: self pairs are neither avoided nor checked (min_self_distance null), and
    # pinocchio's model shows the left wrist inside its upper arm on the returned samples.
    for mode in ("pinv", "hqp"):
        trajectory = run(_fold(mode, False))
        assert trajectory.status == "succeeded" and trajectory.metrics.min_self_distance is None
        _, colliding = SelfReference(_fold(mode, False)).measure(positions(trajectory))
        assert colliding.any()


@pytest.mark.parametrize("mode", ["pinv", "hqp"])
def test_a_folded_arm_is_kept_apart_by_self_clearance(mode):
    body = _fold(mode, 0.02)
    trajectory = run(body)
    assert trajectory.status == "succeeded"
    reference = SelfReference(body)
    Q = positions(trajectory)
    distances, colliding = reference.measure(Q)
    assert not colliding.any()
    measured = _measured_pairs(body)
    least = min(distances[p].min() for p in measured)
    assert trajectory.metrics.min_self_distance == pytest.approx(least, abs=1e-3)
    if mode == "hqp":  # hard dampers: each pair keeps the clearance, or its start distance
        for pair in measured:
            floor = min(0.02, distances[pair][0])
            assert distances[pair].min() >= floor - 1e-3, sorted(pair)
    # The pairs left out as never meeting stay clear on these samples too.
    for pair in set(distances) - measured:
        assert distances[pair].min() > 0.0, sorted(pair)


def test_the_measured_pairs_are_the_non_adjacent_ones_less_the_exempt(rng):
    body = _fold("hqp", 0.02)
    body["workcell"]["allowed_collisions"] = [["left/base_link", "left/wrist_2_link"]]
    reference = SelfReference(body)
    candidates = {reference.names(p) for p in reference.pairs}
    measured = _measured_pairs(body)
    # Adjacent pairs (pinocchio's parent and child) are never measured.
    assert measured <= candidates
    assert frozenset(("left/base_link", "left/wrist_2_link")) not in measured
    # What else is left out never came within NEVER_MARGIN in the service's samples; fresh
    # random configurations agree: none of them comes near.
    left_out = candidates - measured - {frozenset(("left/base_link", "left/wrist_2_link"))}
    assert left_out  # the UR5's wrist_1 and wrist_3 never meet
    workcell = workcell_from_schema(schemas.Workcell.model_validate(body["workcell"]))
    Q = rng.uniform(workcell.lower, workcell.upper, size=(200, workcell.dof))
    distances, _ = reference.measure(Q)
    for pair in left_out:
        assert distances[pair].min() > NEVER_MARGIN / 2, sorted(pair)
    # Pairs that can meet are measured: one of them collides in a sample.
    assert any(distances[pair].min() <= 0.0 for pair in measured)


def test_the_verifier_names_the_self_collision_and_its_time():
    # The trajectory planned without self-clearance, checked with it: it fails where
    # pinocchio's model first shows the collision (no later than that sample).
    body = _fold("pinv", False)
    trajectory = run(body)
    Q = positions(trajectory)
    times = np.array([p.time_from_start for p in trajectory.points])
    v = np.array([p.velocities for p in trajectory.points])
    a = np.array([p.accelerations for p in trajectory.points])
    _, colliding = SelfReference(body).measure(Q)
    first = int(np.argmax(colliding))
    workcell = workcell_from_schema(schemas.Workcell.model_validate(body["workcell"]))
    clearance = Clearance(workcell, [], SelfCheck(0.02, (), Q[0]))
    verifier = Verifier(workcell, clearance, PathTolerance(), (1e-4, 1e-3), hard_position_limits=False,
                        velocity_limit=None, acceleration_limit=None)
    segment = [CheckedSegment(0, 0, len(Q) - 1, CommandedGoal(pin.SE3.Identity()), complete=False)]
    violation = verifier.check(times, Q, v, a, segment).violation
    assert violation.kind == "collision"
    assert violation.detail.startswith("self collision: left/")
    assert times[first - 1] <= violation.time <= times[first]


def test_allowed_collisions_name_bodies_of_one_arm():
    body = _fold("hqp", 0.02)
    with ready_client(app) as client:
        _refused(client, body)


def _refused(client: TestClient, body: dict) -> None:
    for pairs, loc in (
        ([["left/base_link", "left/elbow"]], ["body", "workcell", "allowed_collisions", 0, 1]),
        ([["left/base_link", "left/wrist_2_link"], ["left/base_link", "right/base_link"]],
         ["body", "workcell", "allowed_collisions", 1]),
    ):
        body["workcell"]["allowed_collisions"] = pairs
        response = client.post("/v1/plan", json=body)
        assert response.status_code == 422, response.text
        assert response.headers["content-type"].startswith("application/problem+json")
        assert any(error["loc"] == loc for error in response.json()["errors"]), response.json()
