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
    with pytest.raises(InvalidInput) as large:
        collision_geometry(xml, "base_link", "tool0", meshes, limits=GeometryLimits(max_triangles=1000))
    assert large.value.loc == ("meshes",) and "triangles" in large.value.msg
    # A path on this machine is a URI like any other: not sent, refused.
    local = xml.replace(prefix + "robots/ur_description/meshes/ur5/collision/base.stl", str(Path("/etc/passwd")))
    with pytest.raises(InvalidInput) as absolute:
        collision_geometry(local, "base_link", "tool0", meshes)
    assert absolute.value.loc == ("meshes",) and "/etc/passwd" in absolute.value.msg
