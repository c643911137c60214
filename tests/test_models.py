"""Robot descriptions: DH (both conventions), URDF chains, continuous and prismatic joints,
the catalog. Checked against pinocchio's own URDF models and published numbers."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from conftest import (
    KINOVA_URDF,
    PANDA_FLANGE,
    PANDA_MDH,
    PANDA_URDF,
    UR5_DH,
    UR5_URDF,
    build,
    dh_description,
    erd_urdf,
    example_robot_data_dir,
    pose,
    robot,
    urdf_description,
)
from test_jacobians import PRISMATIC_URDF
from solver.catalog import CATALOG, catalog_chain, model_urdf
from solver.chain import chain_from_urdf
from solver.errors import InvalidInput


def max_pose_gap(workcell, q1, q2) -> float:
    T1, T2 = workcell.tool_poses(np.concatenate([q1, q2]))
    return float(np.abs(T1.homogeneous - T2.homogeneous).max())


def test_ur5_in_dh_matches_ur5_urdf(rng):
    # The DH base frame is the URDF's base_link turned by pi about z (ROS-Industrial convention).
    wc = build({"robots": [
        robot("urdf", urdf_description(UR5_URDF, "base_link", "tool0")),
        robot("dh", dh_description(UR5_DH, "standard"), pose(rz=math.pi)),
    ]})
    for _ in range(20):
        q = rng.uniform(-3, 3, 6)
        assert max_pose_gap(wc, q, q) <= 1e-9


def test_panda_in_modified_dh_matches_panda_urdf(rng):
    wc = build({"robots": [
        robot("urdf", urdf_description(PANDA_URDF, "panda_link0", "panda_link8")),
        robot("mdh", dh_description(PANDA_MDH, "modified"), tool=pose(z=PANDA_FLANGE)),
    ]})
    for _ in range(20):
        q = rng.uniform(-1.7, 1.7, 7)
        assert max_pose_gap(wc, q, q) <= 1e-9


def pinocchio_reference(xml: str, frame: str, angles: dict[str, float]) -> pin.SE3:
    """The frame's pose in pinocchio's own URDF model; continuous joints take (cos, sin)."""
    model = pin.buildModelFromXML(xml)
    data = model.createData()
    q = pin.neutral(model)
    for name, angle in angles.items():
        joint = model.joints[model.getJointId(name)]
        if joint.nq == 2:
            q[joint.idx_q : joint.idx_q + 2] = math.cos(angle), math.sin(angle)
        else:
            q[joint.idx_q] = angle
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[model.getFrameId(frame)]


def test_continuous_joints_are_plain_unbounded_angles(rng):
    xml = erd_urdf(KINOVA_URDF)
    wc = build({"robots": [
        robot("k", urdf_description(KINOVA_URDF, "base", "j2s6s200_end_effector")),
        robot("u", {"catalog": "ur5"}),
    ]})
    assert wc.arms[0].chain.dof == 6  # nq is 9 in pinocchio's own model
    continuous = [j.name for j in wc.arms[0].chain.joints if math.isinf(j.lower)]
    assert continuous == ["j2s6s200_joint_1", "j2s6s200_joint_4", "j2s6s200_joint_6"]
    for _ in range(5):
        q = rng.uniform(1.0, 4.0, 12)  # beyond pi on purpose
        q[6:] = 0.0
        angles = {j.name: q[i] for i, j in enumerate(wc.arms[0].chain.joints)}
        reference = pinocchio_reference(xml, "j2s6s200_end_effector", angles)
        T1, _ = wc.tool_poses(q)
        assert np.abs(T1.homogeneous - reference.homogeneous).max() <= 1e-12


def test_prismatic_urdf_chain_ignores_joints_off_the_chain(rng):
    chain = chain_from_urdf(PRISMATIC_URDF, "base", "l3")
    assert [(j.name, j.kind) for j in chain.joints] == [("turn", "revolute"), ("slide", "prismatic"), ("tilt", "revolute")]
    assert (chain.joints[1].lower, chain.joints[1].upper, chain.joints[1].velocity) == (-0.2, 0.5, 0.3)
    wc = build({"robots": [
        robot("s", {"urdf": {"xml": PRISMATIC_URDF, "base_link": "base", "tip_link": "l3"}}),
        robot("u", {"catalog": "ur5"}),
    ]})
    q = np.zeros(9)
    q[:3] = 0.7, 0.35, -1.1
    reference = pinocchio_reference(PRISMATIC_URDF, "l3", {"turn": 0.7, "slide": 0.35, "tilt": -1.1})
    assert np.abs(wc.tool_poses(q)[0].homogeneous - reference.homogeneous).max() <= 1e-12


def test_chain_may_start_below_the_urdf_root():
    chain = chain_from_urdf(erd_urdf(UR5_URDF), "shoulder_link", "tool0")
    assert [j.name for j in chain.joints][0] == "shoulder_lift_joint" and chain.dof == 5


def test_catalog_copies_are_example_robot_data_files():
    root = example_robot_data_dir()
    assert model_urdf("ur5_robot.urdf") == (root / UR5_URDF).read_text()
    assert model_urdf("panda.urdf") == (root / PANDA_URDF).read_text()


def test_catalog_models():
    assert {name: catalog_chain(name).dof for name in CATALOG} == {"ur5": 6, "panda": 7, "puma560": 6}
    panda = catalog_chain("panda")
    assert [j.acceleration for j in panda.joints] == [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]
    assert panda.joints[3].upper == pytest.approx(-0.0698)


def test_puma560_matches_corke_forward_kinematics():
    # Robotics Toolbox: p560.fkine(qz) has translation (0.4521, -0.15005, 0.4318), identity rotation.
    wc = build({"robots": [robot("p", {"catalog": "puma560"}), robot("u", {"catalog": "ur5"})]})
    T, _ = wc.tool_poses(np.zeros(12))
    assert np.allclose(T.translation, [0.4521, -0.15005, 0.4318], atol=1e-9)
    assert np.allclose(T.rotation, np.eye(3), atol=1e-12)


@pytest.mark.parametrize(
    ("xml", "base", "tip", "field", "message"),
    [
        ("<robot name='x'><link name='a'/><joint", "a", "a", "xml", "malformed XML"),
        ("<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='revolute'>"
         "<parent link='a'/><child link='b'/><axis xyz='0 0 1'/></joint></robot>", "a", "b", "xml", "no <limit>"),
        ("<model/>", "a", "b", "xml", "root element"),
        (PRISMATIC_URDF, "nowhere", "l3", "base_link", "unknown link 'nowhere'"),
        (PRISMATIC_URDF, "base", "nowhere", "tip_link", "unknown link 'nowhere'"),
        (PRISMATIC_URDF, "l3", "base", "tip_link", "not downstream"),
        (PRISMATIC_URDF, "finger", "finger", "tip_link", "no moving joint"),
    ],
)
def test_urdf_errors_name_the_field(xml, base, tip, field, message):
    with pytest.raises(InvalidInput) as raised:
        chain_from_urdf(xml, base, tip)
    assert raised.value.loc == (field,) and message in raised.value.msg
