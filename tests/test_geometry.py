"""The arms' collision models from their URDFs (solver.geometry) against pinocchio's own
GeometryModel built from example-robot-data's full URDF and meshes (an independent
assembly: the whole document, pinocchio's model, its geometry placements), and the refusals
of meshes that are missing, corrupt or too large."""

from __future__ import annotations

import filecmp
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest
from conftest import PANDA_URDF, UR5_URDF, build, erd_urdf, example_robot_data_dir, pose, robot
from in_process import ready_client

from solver.catalog import model_urdf
from solver.errors import InvalidInput
from solver.geometry import GeometryLimits, catalog_mesh_folder, collision_geometry

CHAINS = {"ur5": (UR5_URDF, "ur5_robot.urdf", "base_link", "tool0"),
          "panda": (PANDA_URDF, "panda.urdf", "panda_link0", "panda_link8")}


def reference_geometry(relative: str):
    """pinocchio's model and collision GeometryModel of the whole URDF, meshes from the
    installed example-robot-data."""
    path = example_robot_data_dir() / relative
    share = str(example_robot_data_dir().parent.parent)
    model, collision, _ = pin.buildModelsFromUrdf(str(path), [share], geometry_types=[pin.COLLISION, pin.VISUAL])
    return model, collision


def test_the_vendored_meshes_are_example_robot_datas():
    vendored = catalog_mesh_folder() / "example-robot-data" / "robots"
    files = sorted(p for p in vendored.rglob("*.stl"))
    assert len(files) == 17
    for path in files:
        assert filecmp.cmp(path, example_robot_data_dir() / path.relative_to(vendored), shallow=False)


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_collision_shapes_sit_where_pinocchios_full_model_puts_them(name, rng):
    erd_relative, vendored, base_link, tip_link = CHAINS[name]
    ours = collision_geometry(model_urdf(vendored), base_link, tip_link, {}, catalog=True)
    model, reference = reference_geometry(erd_relative)
    data, reference_data = model.createData(), pin.GeometryData(reference)
    by_name = {g.name: g for g in reference.geometryObjects}
    # Every collision object on the chain and fixed to it is there (the fingers, on their own
    # prismatic joints, are not part of the chain).
    on_chain = {g.name for g in reference.geometryObjects if "finger" not in g.name}
    assert {g.name for g in ours} == on_chain
    wc = build({"robots": [robot("a", {"catalog": name}, pose(0.4, -0.1, 0.2, 0.1, -0.2, 0.3)),
                           robot("b", {"catalog": name}, pose(x=1.0))]})
    base = wc.arms[0].base
    base_link_in_world = None
    for trial in range(5):
        q = wc.lower + rng.uniform(0.05, 0.95, wc.dof) * (wc.upper - wc.lower)
        q = np.where(np.isfinite(q), q, rng.uniform(-3, 3, wc.dof))
        pin.forwardKinematics(wc.model, wc.data, q)
        reference_q = pin.neutral(model)
        for k, joint in enumerate(wc.arms[0].chain.joints):
            joint_model = model.joints[model.getJointId(joint.name)]
            if joint_model.nq == 2:  # continuous: (cos, sin)
                reference_q[joint_model.idx_q:joint_model.idx_q + 2] = np.cos(q[k]), np.sin(q[k])
            else:
                reference_q[joint_model.idx_q] = q[k]
        pin.framesForwardKinematics(model, data, reference_q)
        pin.updateGeometryPlacements(model, data, reference, reference_data)
        base_link_in_world = base * data.oMf[model.getFrameId(base_link)].inverse()
        for g in ours:
            placement = (wc.data.oMi[wc.model.getJointId(f"{wc.arms[0].name}/{g.joint}")] if g.joint else base) * g.placement
            expected = base_link_in_world * reference_data.oMg[reference.getGeometryId(g.name)]
            assert np.abs(placement.homogeneous - expected.homogeneous).max() <= 1e-9, g.name
            assert type(g.shape) is type(by_name[g.name].geometry)
    assert base_link_in_world is not None


def test_two_ur5s_mesh_distances_equal_those_on_pinocchios_own_placements(rng):
    # The distance between every left-right pair of mesh objects, from our placements with
    # coal, against coal on pinocchio's reference objects at the placements its full model
    # gives them (each arm by its own reference configuration and base).
    erd_relative, vendored, base_link, tip_link = CHAINS["ur5"]
    ours = collision_geometry(model_urdf(vendored), base_link, tip_link, {}, catalog=True)
    wc = build({"robots": [robot("left", {"catalog": "ur5"}), robot("right", {"catalog": "ur5"}, pose(x=0.7, rz=np.pi))]})
    right_base = wc.arms[1].base
    model, reference = reference_geometry(erd_relative)
    data, reference_data = model.createData(), pin.GeometryData(reference)
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    for trial in range(4):
        q = rng.uniform(-1.5, 1.5, wc.dof)
        pin.forwardKinematics(wc.model, wc.data, q)
        world = []
        for arm, base in zip(wc.arms, (wc.arms[0].base, right_base)):
            world.append([(wc.data.oMi[wc.model.getJointId(f"{arm.name}/{g.joint}")] if g.joint else base) * g.placement for g in ours])
        placed = []
        for arm_index, base in enumerate((wc.arms[0].base, right_base)):
            reference_q = pin.neutral(model)
            for k, joint in enumerate(wc.arms[arm_index].chain.joints):
                reference_q[model.joints[model.getJointId(joint.name)].idx_q] = q[6 * arm_index + k]
            pin.framesForwardKinematics(model, data, reference_q)
            pin.updateGeometryPlacements(model, data, reference, reference_data)
            root = base * data.oMf[model.getFrameId(base_link)].inverse()
            placed.append({g.name: root * reference_data.oMg[i] for i, g in enumerate(reference.geometryObjects)})
        for a, left in zip(ours, world[0]):
            for b, right in zip(ours, world[1]):
                result.clear()
                ours_distance = coal.distance(a.shape, coal.Transform3s(left.rotation, left.translation),
                                              b.shape, coal.Transform3s(right.rotation, right.translation), request, result)
                result.clear()
                ga, gb = reference.geometryObjects[reference.getGeometryId(a.name)], reference.geometryObjects[reference.getGeometryId(b.name)]
                pa, pb = placed[0][a.name], placed[1][b.name]
                theirs = coal.distance(ga.geometry, coal.Transform3s(pa.rotation, pa.translation),
                                       gb.geometry, coal.Transform3s(pb.rotation, pb.translation), request, result)
                assert ours_distance == pytest.approx(theirs, abs=1e-9)


def test_inline_meshes_replace_files_and_bad_ones_are_refused_naming_the_uri():
    xml = erd_urdf(UR5_URDF)
    folder = catalog_mesh_folder() / "example-robot-data"
    prefix = "package://example-robot-data/"
    meshes = {prefix + str(p.relative_to(folder)): p.read_bytes() for p in (folder / "robots" / "ur_description").rglob("*.stl")}
    inline = collision_geometry(xml, "base_link", "tool0", meshes)
    vendored = collision_geometry(xml, "base_link", "tool0", {}, catalog=True)
    assert [g.shape.num_tris if hasattr(g.shape, "num_tris") else 0 for g in inline] == [
        g.shape.num_tris if hasattr(g.shape, "num_tris") else 0 for g in vendored]
    # Not sent (and not a catalog robot): refused, never looked for on disk.
    with pytest.raises(InvalidInput) as missing:
        collision_geometry(xml, "base_link", "tool0", {})
    assert missing.value.loc == ("meshes",) and "base.stl" in missing.value.msg
    forearm = prefix + "robots/ur_description/meshes/ur5/collision/forearm.stl"
    for corrupt in (b"", b"solid nothing\nendsolid", b"\x00" * 84 + b"\xff" * 7):
        with pytest.raises(InvalidInput) as bad:
            collision_geometry(xml, "base_link", "tool0", {**meshes, forearm: corrupt})
        assert bad.value.loc == ("meshes", forearm)
    from test_parts import FLAT_STL

    with pytest.raises(InvalidInput) as flat:  # a plate has no hull
        collision_geometry(xml, "base_link", "tool0", {**meshes, forearm: FLAT_STL})
    assert flat.value.loc == ("meshes", forearm) and "plane" in flat.value.msg
    with pytest.raises(InvalidInput) as large:
        collision_geometry(xml, "base_link", "tool0", meshes, limits=GeometryLimits(max_triangles=1000))
    assert large.value.loc == ("meshes",) and "triangles" in large.value.msg
    # A path on this machine is a URI like any other: not sent, refused.
    base = prefix + "robots/ur_description/meshes/ur5/collision/base.stl"
    local = xml.replace(base, str(Path("/etc/passwd")))
    with pytest.raises(InvalidInput) as absolute:
        collision_geometry(local, "base_link", "tool0", {k: v for k, v in meshes.items() if k != base})
    assert absolute.value.loc == ("meshes",) and "/etc/passwd" in absolute.value.msg
    # A mesh sent under a URI the URDF does not name (a typo) is refused, naming it.
    with pytest.raises(InvalidInput) as unknown:
        collision_geometry(xml, "base_link", "tool0", {**meshes, prefix + "robots/typo.stl": b"x"})
    assert unknown.value.loc == ("meshes", prefix + "robots/typo.stl")


def _reference_distances(body: dict, q_samples: np.ndarray, margin: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Per sample, the least obstacle distance and the least distance between the two arms,
    by pinocchio alone: each arm's model and collision GeometryModel from example-robot-data's
    full UR5 URDF and meshes, placed by its base, plus the flange-to-held-part capsule Tandem
    adds per arm and the request's spheres; one GeometryModel holds them all and
    pin.computeDistance measures every arm object against every sphere, and every pair of one
    arm's object and the other's except the two hands (the objects on each arm's last joint:
    the parts meet by design). Only pairs that coal's collision check (security margin
    `margin`) finds within `margin` are measured; a sample with none gets inf, so a minimum
    above `margin` fails a comparison rather than passing it. Every 25th sample also measures
    every pair, to show the culling drops no closer pair."""
    model, arm_geometry = reference_geometry(UR5_URDF)
    data, arm_data = model.createData(), pin.GeometryData(arm_geometry)
    robots = body["workcell"]["robots"]
    bases = [build(body["workcell"]).arms[k].base for k in range(2)]
    both = pin.GeometryModel()
    objects = []  # (arm or -1 for a sphere, reference object index or None for the capsule, hand)
    for arm in range(2):
        for index, g in enumerate(arm_geometry.geometryObjects):
            both.addGeometryObject(pin.GeometryObject(f"{arm}/{g.name}", 0, pin.SE3.Identity(), g.geometry))
            objects.append((arm, index, model.names[g.parentJoint] == "wrist_3_joint"))
        radius = robots[arm].get("link_radius", 0.05)
        length = robots[arm]["tool"]["position"]["z"]
        both.addGeometryObject(pin.GeometryObject(f"{arm}/tool", 0, pin.SE3.Identity(), coal.Capsule(radius, length)))
        objects.append((arm, None, True))
    spheres = [o for o in body["workcell"].get("obstacles", []) if o["type"] == "sphere"]
    assert len(spheres) == len(body["workcell"].get("obstacles", []))
    for k, sphere in enumerate(spheres):
        center = np.array([sphere["center"].get(axis, 0.0) for axis in "xyz"])
        both.addGeometryObject(pin.GeometryObject(f"sphere{k}", 0, pin.SE3(np.eye(3), center), coal.Sphere(sphere["radius"])))
        objects.append((-1, None, False))
    arm_pairs = [(i, j) for i, (a, _, hand_a) in enumerate(objects) for j, (b, _, hand_b) in enumerate(objects)
                 if a == 0 and b == 1 and not (hand_a and hand_b)]
    obstacle_pairs = [(i, j) for i, (a, _, _) in enumerate(objects) for j, (b, _, _) in enumerate(objects) if a >= 0 and b == -1]
    for i, j in arm_pairs + obstacle_pairs:
        both.addCollisionPair(pin.CollisionPair(i, j))
    both_data = pin.GeometryData(both)
    for request in both_data.collisionRequests:
        request.security_margin = margin
        request.enable_contact = False
    for k, (owner, _, _) in enumerate(objects):
        if owner == -1:  # the spheres stay where the model put them
            both_data.oMg[k] = both.geometryObjects[k].placement
    tool0 = model.getFrameId("tool0")
    arm_minima, obstacle_minima = [], []
    for q in q_samples:
        for arm in range(2):
            reference_q = pin.neutral(model)
            for k in range(6):
                reference_q[model.joints[k + 1].idx_q] = q[6 * arm + k]
            pin.framesForwardKinematics(model, data, reference_q)
            pin.updateGeometryPlacements(model, data, arm_geometry, arm_data)
            root = bases[arm] * data.oMf[model.getFrameId("base_link")].inverse()
            for k, (owner, index, _) in enumerate(objects):
                if owner != arm:
                    continue
                if index is None:  # the capsule along the tool's z from the flange, centred
                    length = robots[arm]["tool"]["position"]["z"]
                    both_data.oMg[k] = root * data.oMf[tool0] * pin.SE3(np.eye(3), np.array([0.0, 0.0, length / 2]))
                else:
                    both_data.oMg[k] = root * arm_data.oMg[index]
        distances = _near_pair_distances(both, both_data, margin, full=len(arm_minima) % 25 == 0)
        arm_minima.append(min(distances[: len(arm_pairs)], default=np.inf))
        obstacle_minima.append(min(distances[len(arm_pairs):], default=np.inf))
    return np.array(obstacle_minima), np.array(arm_minima)


def _near_pair_distances(both, both_data, margin: float, full: bool) -> list[float]:
    """Per collision pair, pinocchio's computeDistance where coal's check with a security
    margin finds the pair within `margin`, inf elsewhere; `full`: every pair measured, and
    the culled ones shown to lie beyond `margin`."""
    pin.computeCollisions(both, both_data, False)
    near = [result.isCollision() for result in both_data.collisionResults]
    distances = [pin.computeDistance(both, both_data, p).min_distance if near[p] or full else np.inf
                 for p in range(len(near))]
    if full:
        assert all(d >= margin - 1e-9 for d, close in zip(distances, near) if not close)
        distances = [d if close else np.inf for d, close in zip(distances, near)]
    return distances


@pytest.mark.parametrize("mode", ["pinv", "hqp"])
def test_the_reported_arm_distance_is_pinocchios_on_the_returned_samples(mode):
    # The reversal example (two catalog UR5s, arm clearance 2 cm): its min_arm_distance,
    # measured on the real meshes, against pinocchio's computeDistance on every returned sample.
    from planning import example, positions, run

    body = {**example("reversal_then_mate"), "mode": mode}
    trajectory = run(body)
    assert trajectory.status == "succeeded"
    # pairs farther than the reported minimum plus 2 cm cannot hold the true one
    reference = _reference_distances(body, positions(trajectory), trajectory.metrics.min_arm_distance + 0.02)[1]
    assert trajectory.metrics.min_arm_distance == pytest.approx(reference.min(), abs=1e-3)
    assert reference.min() >= 0.02 - 1e-3  # the requested clearance holds on the real geometry


def _inline_ur5_request() -> dict:
    """The square with its right UR5 as a URDF of its own, every collision mesh sent inline."""
    import base64

    from planning import example

    folder = catalog_mesh_folder() / "example-robot-data"
    meshes = {"package://example-robot-data/" + str(p.relative_to(folder)): base64.b64encode(p.read_bytes()).decode()
              for p in (folder / "robots" / "ur_description" / "meshes" / "ur5" / "collision").glob("*.stl")}
    request = example("square_two_ur5")
    request["workcell"]["robots"][1]["description"] = {
        "urdf": {"xml": erd_urdf(UR5_URDF), "base_link": "base_link", "tip_link": "tool0", "meshes": meshes}}
    return request


FOREARM = "package://example-robot-data/robots/ur_description/meshes/ur5/collision/forearm.stl"
MESHES = ["body", "workcell", "robots", 1, "description", "urdf", "meshes"]


@pytest.mark.parametrize(
    ("change", "loc", "words"),
    [
        (lambda m: m.update({"package://example-robot-data/robots/typo.stl": "AAAA"}), MESHES + ["package://example-robot-data/robots/typo.stl"], "names no mesh"),
        (lambda m: m.update({FOREARM: "AAAA"}), MESHES + [FOREARM], "could not be read"),
        (lambda m: m.update({FOREARM: "not base64!"}), MESHES + [FOREARM], "not valid base64"),
    ],
)
def test_bad_meshes_are_422_naming_the_mesh(change, loc, words):
    from service.app import app

    request = _inline_ur5_request()
    change(request["workcell"]["robots"][1]["description"]["urdf"]["meshes"])
    with ready_client(app) as client:
        response = client.post("/v1/plan", json=request)
    assert response.status_code == 422 and response.headers["content-type"] == "application/problem+json", response.text
    errors = response.json()["errors"]
    assert any(e["loc"] == loc and words in e["msg"] for e in errors), errors


def test_inline_meshes_plan_like_the_catalogs_and_a_missing_one_falls_back_to_capsules_with_a_warning():
    from planning import example, run

    request = _inline_ur5_request()
    request["secondary"] = {"arm_clearance": True}
    inline, catalog = run(request), run({**example("square_two_ur5"), "secondary": {"arm_clearance": True}})
    assert inline.status == catalog.status == "succeeded" and not inline.warnings
    assert inline.metrics.min_arm_distance == pytest.approx(catalog.metrics.min_arm_distance, abs=1e-9)
    # 'auto' with a mesh missing: the arm's capsules, said so; 'urdf': refused, naming meshes.
    del request["workcell"]["robots"][1]["description"]["urdf"]["meshes"][FOREARM]
    fallback = run(request)
    assert fallback.status == "succeeded"
    assert any(w.startswith("right: ") and "forearm.stl" in w and "capsules" in w for w in fallback.warnings), fallback.warnings
    request["workcell"]["robots"][1]["collision"] = "urdf"
    with pytest.raises(InvalidInput) as strict:
        run(request)
    assert strict.value.loc[-1] == "meshes" and "forearm.stl" in strict.value.msg


def test_too_many_triangles_is_refused_before_planning():
    import schemas
    from solver.convert import workcell_from_schema

    request = _inline_ur5_request()
    limits = GeometryLimits(max_triangles=1000)
    with pytest.raises(InvalidInput) as large:
        collision_geometry(request["workcell"]["robots"][1]["description"]["urdf"]["xml"], "base_link", "tool0",
                           {k: __import__("base64").b64decode(v) for k, v in request["workcell"]["robots"][1]["description"]["urdf"]["meshes"].items()},
                           limits=limits)
    assert "triangles" in large.value.msg
    assert workcell_from_schema(schemas.Workcell.model_validate(request["workcell"])).arms[1].geometry


def test_the_fixture_the_capsules_miss_is_kept_clear_of_the_real_upper_arm():
    # examples/fixture_two_ur5.json: a 2 cm peg 8 mm from the left UR5's upper arm, which sits
    # 0.136 m off the line between its joints. Without obstacle avoidance, the capsule model
    # passes the square as 13 cm clear, while its samples drive the real upper arm into the
    # peg; the real model refuses that path (a collision), and with avoidance keeps the peg
    # clear in both modes. Distances by pinocchio's computeDistance on the returned samples.
    from planning import example, positions, run

    body = example("fixture_two_ur5")
    unaware = {**body, "secondary": {**body["secondary"], "obstacle_avoidance": False}}
    capsules = {**unaware, "workcell": {**body["workcell"], "robots": [{**r, "collision": "capsules"} for r in body["workcell"]["robots"]]}}
    blind = run(capsules)
    assert blind.status == "succeeded" and blind.metrics.min_obstacle_distance > 0.1
    assert _reference_distances(body, positions(blind))[0].min() < -0.005  # the real arm would hit it
    refused = run(unaware)
    assert refused.status == "failed" and refused.failure.kind == "collision"
    for mode in ("pinv", "hqp"):
        trajectory = run({**body, "mode": mode})
        assert trajectory.status == "succeeded"
        obstacle = _reference_distances(body, positions(trajectory), trajectory.metrics.min_obstacle_distance + 0.02)[0]
        assert obstacle.min() > 0.0
        assert trajectory.metrics.min_obstacle_distance == pytest.approx(obstacle.min(), abs=1e-3)


def _standard_dh(rows, q):
    """Each joint's frame (the frame it moves in, after its own motion) by standard DH
    (Rz(theta) Tz(d) Tx(a) Rx(alpha)), numpy only: [T_0, T_1, ...]."""
    frames, T = [np.eye(4)], np.eye(4)
    for (a, alpha, d, kind), x in zip(rows, q):
        theta, dd = (x, d) if kind == "revolute" else (0.0, d + x)
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        T = T @ np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st],
                          [0, sa, ca, dd], [0, 0, 0, 1]])
        frames.append(T)
    return frames


def test_a_prismatic_links_capsule_covers_its_travel():
    """The Stanford arm's boom (joint 3, prismatic, -0.3..0.6 m) at 0.5 m: its capsule runs
    from the boom's tip back over the whole stroke (docs/choices.md). A 3 cm sphere on the boom's
    middle, computed here by DH in numpy, collides at the start: start_collision naming it
    (once the boom was a sphere at its tip, 0.45 m away)."""
    from conftest import STANFORD_DH, dh_description

    from service.app import app

    rows = [(*row[:3], row[3] if len(row) > 3 else "revolute") for row in STANFORD_DH]
    q_arm = [0.3, -0.4, 0.5, 0.2, 0.3, 0.1]
    frames = _standard_dh(rows, q_arm)
    tip = frames[3][:3, 3]  # joint 3's frame slid out by q3 (d = q3)
    axis = frames[2][:3, 2]  # the boom's axis: z of the frame before it
    stroke = 0.6 - (-0.3)
    middle = tip - axis * stroke / 2
    assert np.linalg.norm(middle - tip) == pytest.approx(0.45)
    body = {
        "workcell": {
            "robots": [robot("left", dh_description(STANFORD_DH, "standard")),
                       robot("right", {"catalog": "ur5"}, pose(x=2.5, rz=np.pi))],
            "obstacles": [{"type": "sphere", "center": dict(zip("xyz", map(float, middle))), "radius": 0.03}],
        },
        "start": q_arm + [0.0, -1.5, 1.5, -1.5, -1.5, 0.0],
        "tasks": [{"type": "move", "waypoints": [{"position": {"z": 0.5}}]}],
    }
    with ready_client(app) as client:
        answer = client.post("/v1/plan", json=body).json()
    assert answer["failure"]["kind"] == "start_collision", answer["failure"]
    # on the capsule's axis: the distance is minus both radii (0.03 + link_radius 0.05)
    assert "left/link3 and obstacle 0, distance -0.08 m" in answer["failure"]["detail"], answer["failure"]
