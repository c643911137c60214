"""Workcells from one model with two tips (workcell.model): joints on the way to both tips
are shared, counted once, first, named shared/<joint>. J_R against finite differences of
T_R computed by pinocchio's own model of the whole URDF (example-robot-data's PR2: its torso
lift shared by two 7-joint arms), and two UR5s on a turning waist planning the screw."""

from __future__ import annotations

import copy

import numpy as np
import pinocchio as pin
import pytest
from conftest import example_robot_data_dir
from in_process import ready_client
from planning import example, positions, run
from urdf_samples import torso_two_ur5_urdf

import schemas
from service.app import app
from solver.convert import workcell_from_schema
from solver.errors import InvalidInput
from solver.jacobians import KinematicState, relative_jacobian_from_u_chain


def _pr2_workcell() -> dict:
    xml = (example_robot_data_dir() / "pr2_description/urdf/pr2.urdf").read_text()
    return {"model": {"description": {"urdf": {"xml": xml, "base_link": "base_link"}},
                      "arms": [{"name": "left", "tip_link": "l_wrist_roll_link"},
                               {"name": "right", "tip_link": "r_wrist_roll_link"}]}}


def test_pr2_shares_its_torso_and_J_R_is_the_derivative_of_pinocchios_T_R(rng):
    body = _pr2_workcell()
    workcell = workcell_from_schema(schemas.Workcell.model_validate(body))
    assert workcell.joint_names[0] == "shared/torso_lift_joint" and workcell.dof == 15
    assert [n.split("/")[0] for n in workcell.joint_names] == ["shared"] + ["left"] * 7 + ["right"] * 7
    # The reference: pinocchio's model of the whole URDF (casters, head, grippers and all).
    full = pin.buildModelFromXML(body["model"]["description"]["urdf"]["xml"])
    data = full.createData()
    columns = [full.joints[full.getJointId(name.split("/", 1)[1])].idx_v for name in workcell.joint_names]
    tips = [full.getFrameId(arm["tip_link"], pin.BODY) for arm in body["model"]["arms"]]

    def relative_pose(q: np.ndarray) -> pin.SE3:
        v = np.zeros(full.nv)
        v[columns] = q
        pin.framesForwardKinematics(full, data, pin.integrate(full, pin.neutral(full), v))
        return data.oMf[tips[0]].actInv(data.oMf[tips[1]])

    h = 1e-6
    for _ in range(4):
        bounded = np.isfinite(workcell.lower) & np.isfinite(workcell.upper)
        lower, upper = np.where(bounded, workcell.lower, -2.0), np.where(bounded, workcell.upper, 2.0)
        q = lower + rng.uniform(0.05, 0.95, workcell.dof) * (upper - lower)
        J_R = KinematicState(workcell, q).relative_jacobian()
        ours = KinematicState(workcell, q).relative_pose
        reference = relative_pose(q)
        np.testing.assert_allclose(ours.homogeneous, reference.homogeneous, atol=1e-9)
        for j in range(workcell.dof):
            dq = np.zeros(workcell.dof)
            dq[j] = h
            ahead, back = relative_pose(q + dq), relative_pose(q - dq)
            linear = (ahead.translation - back.translation) / (2 * h)
            angular = pin.log3(ahead.rotation @ back.rotation.T) / (2 * h)
            np.testing.assert_allclose(J_R[:, j], np.concatenate([linear, angular]), atol=1e-7)
        assert not J_R[:, 0].any()  # the torso moves both tools alike: zero by construction
        np.testing.assert_allclose(relative_jacobian_from_u_chain(workcell, q), J_R, atol=1e-9)


def _torso_screw(mode: str, secondary: dict | None = None) -> dict:
    """The screw example's two UR5s as one robot: both on a 1 m plate that turns on a waist."""
    body = example("screw_nut_bolt")
    tools = [robot["tool"] for robot in body["workcell"]["robots"]]
    body["workcell"] = {"model": {
        "description": {"urdf": {"xml": torso_two_ur5_urdf(), "base_link": "base_link"}},
        "base": {"position": {"x": 0.5}}, "link_radius": 0.03,
        "arms": [{"name": "left", "tip_link": "left_tool0", "tool": tools[0]},
                 {"name": "right", "tip_link": "right_tool0", "tool": tools[1]}]}}
    body.update(mode=mode, start=[0.0] + body["start"], secondary=secondary or {})
    return body


@pytest.mark.parametrize("mode", ["pinv", "hqp"])
def test_two_ur5s_on_a_waist_plan_the_screw(mode):
    body = _torso_screw(mode)
    trajectory = run(body)
    assert trajectory.status == "succeeded", trajectory.reason
    assert trajectory.joint_names[0] == "shared/waist" and len(trajectory.joint_names) == 13


def test_the_waist_helps_the_self_motion():
    # The left tool asked (an absolute orientation) to turn 0.1 rad about the world's z while
    # the screw goes on: the waist turns the whole pair, which the relative task never sees.
    body = _torso_screw("pinv")
    workcell = workcell_from_schema(schemas.Workcell.model_validate(body["workcell"]))
    start = KinematicState(workcell, np.array(body["start"])).tool_poses[0]
    target = pin.Quaternion(pin.utils.rotate("z", 0.1) @ start.rotation)
    body["secondary"] = {"absolute": [{"type": "orientation", "robot": "left", "target": {
        "x": target.x, "y": target.y, "z": target.z, "w": target.w}}]}
    trajectory = run(body)
    assert trajectory.status == "succeeded", trajectory.reason
    Q = positions(trajectory)
    assert np.ptp(Q[:, 0]) > 0.05  # the waist moved
    end = KinematicState(workcell, Q[-1]).tool_poses[0]
    assert np.linalg.norm(pin.log3(end.rotation @ start.rotation.T)) == pytest.approx(0.1, abs=0.01)


def test_bad_shared_models_are_422s_naming_the_field():
    base = _pr2_workcell()["model"]
    cases = [
        ({**base, "arms": [{"name": "left", "tip_link": "no_such_link"}, base["arms"][1]]},
         ("model", "arms", 0, "tip_link")),
        ({**base, "arms": [{"name": "left", "tip_link": "torso_lift_link"}, base["arms"][1]]},
         ("model", "arms", 0, "tip_link")),  # on the way to the other tip: no joint of its own
        ({**base, "description": {"urdf": {**base["description"]["urdf"], "base_link": "l_shoulder_pan_link"}}},
         ("model", "arms", 1, "tip_link")),  # the right arm does not hang from the left shoulder
    ]
    for model, loc in cases:
        with pytest.raises(InvalidInput) as refused:
            workcell_from_schema(schemas.Workcell.model_validate({"model": model}))
        assert refused.value.loc == loc, refused.value
    with ready_client(app) as client:
        body = _torso_screw("pinv")
        both = copy.deepcopy(body)
        both["workcell"]["robots"] = example("screw_nut_bolt")["workcell"]["robots"]
        response = client.post("/v1/plan", json=both)
        assert response.status_code == 422 and "robots" in response.json()["detail"]
        kinematics = client.post("/v1/kinematics", json={"workcell": body["workcell"], "positions": body["start"]})
        assert kinematics.status_code == 200, kinematics.text
        assert kinematics.json()["joint_names"][0] == "shared/waist"
        compared = client.post("/v1/compare", json=body)
        assert compared.status_code == 200, compared.text
        assert {compared.json()[m]["status"] for m in ("pinv", "hqp")} == {"succeeded"}


def test_clearances_no_shared_model_can_keep_are_422s_naming_the_field():
    """A torso's bodies count against both arms' bounds (once a 500: the shared bodies had no
    place among the arms' reaches); a clearance within them still plans."""
    with ready_client(app) as client:
        for field, metres in (("arm_clearance", 910.0), ("self_clearance", 67.0)):
            body = _torso_screw("hqp")
            body["secondary"][field] = metres
            for path in ("/v1/plan", "/v1/compare"):
                response = client.post(path, json=body)
                assert response.status_code == 422, response.text
                assert response.json()["errors"][0]["loc"][-2:] == ["secondary", field], response.text
        body = _torso_screw("hqp")
        body["secondary"]["arm_clearance"] = 0.01
        response = client.post("/v1/plan", json=body)
        assert response.status_code == 200 and response.json()["status"] == "succeeded", response.text
