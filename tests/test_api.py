"""The HTTP contract through the app: /healthz, /readyz, /v1/robots, /v1/kinematics and
every invalid-input case as a 422 problem+json naming the field."""

from __future__ import annotations

import json
import math

import numpy as np
import pinocchio as pin
import pytest
from conftest import PANDA_URDF, erd_urdf, two_ur5_workcell_dict
from in_process import ready_client

from service.app import app


@pytest.fixture(scope="module")
def client():
    with ready_client(app) as test_client:
        yield test_client


def kinematics_body(positions=None) -> dict:
    return {"workcell": two_ur5_workcell_dict(), "positions": positions if positions is not None else [0.3, -1.2, 1.4, -0.5, 1.1, 0.2] * 2}


def se3(pose: dict) -> pin.SE3:
    p, q = pose["position"], pose["orientation"]
    return pin.SE3(pin.Quaternion(q["w"], q["x"], q["y"], q["z"]).toRotationMatrix(), np.array([p["x"], p["y"], p["z"]]))


def test_health_and_readiness(client):
    assert client.get("/healthz").json() == {"status": "ok"}
    assert client.get("/readyz").status_code == 200


def test_catalog_lists_models_with_limits(client):
    entries = {e["name"]: e for e in client.get("/v1/robots").json()}
    assert {"ur5", "panda", "puma560"} <= set(entries)
    assert entries["ur5"]["joint_count"] == 6 and entries["panda"]["joint_count"] == 7
    assert entries["panda"]["limits"][3] == {"lower": -3.0718, "upper": -0.0698, "velocity": 2.175, "acceleration": 12.5,
                                             "jerk": 7500.0}
    assert entries["ur5"]["limits"][0]["jerk"] is None  # UR publishes none


def test_kinematics_response_is_consistent(client):
    response = client.post("/v1/kinematics", json=kinematics_body())
    assert response.status_code == 200
    body = response.json()
    assert body["joint_names"][0] == "left/shoulder_pan_joint" and body["joint_names"][6] == "right/shoulder_pan_joint"
    T1, T2 = (se3(p) for p in body["tool_poses"])
    T_R = se3(body["relative_pose"])
    assert np.abs((T1.actInv(T2)).homogeneous - T_R.homogeneous).max() < 1e-12
    J_R = np.array(body["jacobians"]["relative"])
    J_RD = np.array(body["jacobians"]["relative_distance"])
    J_RP = np.array(body["jacobians"]["relative_position"])
    assert J_R.shape == (6, 12) and J_RD.shape == (4, 12) and J_RP.shape == (3, 12)
    p_hat = T_R.translation / np.linalg.norm(T_R.translation)
    assert np.allclose(J_RD[0], p_hat @ J_RP) and np.allclose(J_RD[1:], J_R[3:]) and np.allclose(J_RP, J_R[:3])
    assert np.allclose(body["singular_values"], np.linalg.svd(J_R, compute_uv=False))


def test_non_unit_quaternion_is_normalised(client):
    body = kinematics_body()
    unit = client.post("/v1/kinematics", json=body).json()
    for robot in body["workcell"]["robots"]:
        robot["tool"]["orientation"] = {k: 3.0 * v for k, v in robot["tool"]["orientation"].items()}
    scaled = client.post("/v1/kinematics", json=body).json()
    assert np.allclose(np.array(scaled["jacobians"]["relative"]), np.array(unit["jacobians"]["relative"]), atol=1e-12)


def with_change(change) -> dict:
    body = kinematics_body()
    change(body)
    return body


def robot2(body) -> dict:
    return body["workcell"]["robots"][1]


def _no_limit_urdf() -> str:
    return erd_urdf(PANDA_URDF).replace('<limit effort="87.0" lower="-1.7628" upper="1.7628" velocity="2.175"/>', "")


INVALID = {
    "wrong joint count": (lambda b: b.update(positions=[0.0] * 11), ["body", "positions"], "expected 12"),
    "NaN position": (lambda b: b["positions"].__setitem__(3, math.nan), ["body", "positions", 3], "finite"),
    "infinite base": (lambda b: robot2(b)["base"]["position"].update(x=math.inf), ["body", "workcell", "robots", 1, "base", "position", "x"], "finite"),
    "zero quaternion": (lambda b: robot2(b)["tool"].update(orientation={"x": 0, "y": 0, "z": 0, "w": 0}), ["body", "workcell", "robots", 1, "tool", "orientation"], "non-zero"),
    "unknown tip link": (lambda b: robot2(b)["description"]["urdf"].update(tip_link="tool9"), ["body", "workcell", "robots", 1, "description", "urdf", "tip_link"], "unknown link 'tool9'"),
    "unknown base link": (lambda b: robot2(b)["description"]["urdf"].update(base_link="plinth"), ["body", "workcell", "robots", 1, "description", "urdf", "base_link"], "unknown link 'plinth'"),
    "malformed URDF": (lambda b: robot2(b)["description"]["urdf"].update(xml="<robot name='r'><link name='base_link'>"), ["body", "workcell", "robots", 1, "description", "urdf", "xml"], "malformed XML"),
    "revolute joint without limits": (
        lambda b: robot2(b)["description"].update(urdf={"xml": _no_limit_urdf(), "base_link": "panda_link0", "tip_link": "panda_link8"}),
        ["body", "workcell", "robots", 1, "description", "urdf", "xml"], "'panda_joint2' is revolute but has no <limit>"),
    "DH row missing a field": (
        lambda b: robot2(b).update(description={"dh": {"convention": "standard", "links": [{"a": 0.1, "alpha": 0.0, "lower": -1, "upper": 1, "velocity": 1, "acceleration": 1}]}}),
        ["body", "workcell", "robots", 1, "description", "dh", "links", 0, "d"], "Field required"),
    "DH unknown convention": (
        lambda b: robot2(b).update(description={"dh": {"convention": "craig", "links": []}}),
        ["body", "workcell", "robots", 1, "description", "dh", "convention"], "standard"),
    "two descriptions": (lambda b: robot2(b)["description"].update(catalog="ur5"), ["body", "workcell", "robots", 1, "description"], "exactly one"),
    "unknown catalog robot": (lambda b: robot2(b).update(description={"catalog": "ur55"}), ["body", "workcell", "robots", 1, "description", "catalog"], "'ur5', 'panda' or 'puma560'"),
    "unknown field": (lambda b: robot2(b).update(base_pose={}), ["body", "workcell", "robots", 1, "base_pose"], "Extra inputs"),
    "same robot names": (lambda b: robot2(b).update(name="left"), ["body", "workcell", "robots", 1, "name"], "names must differ"),
    "one robot": (lambda b: b["workcell"]["robots"].pop(), ["body", "workcell", "robots"], "at least 2"),
    "link radius count": (lambda b: robot2(b).update(link_radius=[0.05, 0.05]), ["body", "workcell", "robots", 1, "link_radius"], "one per link"),
}


@pytest.mark.parametrize("case", list(INVALID))
def test_invalid_input_is_a_422_problem_naming_the_field(client, case):
    change, loc, message = INVALID[case]
    body = with_change(change)
    response = client.post("/v1/kinematics", content=json.dumps(body, allow_nan=True), headers={"content-type": "application/json"})
    assert response.status_code == 422, response.text
    assert response.headers["content-type"] == "application/problem+json"
    problem = response.json()
    assert problem["status"] == 422 and problem["title"] and problem["detail"]
    assert any(e["loc"] == loc and message in e["msg"] for e in problem["errors"]), problem["errors"]


def test_malformed_json_is_a_422_problem(client):
    response = client.post("/v1/kinematics", content="{", headers={"content-type": "application/json"})
    assert response.status_code == 422 and response.headers["content-type"] == "application/problem+json"


def test_wrong_method_is_a_405_problem_keeping_allow(client):
    response = client.get("/v1/kinematics")
    assert response.status_code == 405 and response.headers["allow"] == "POST"
    assert response.headers["content-type"] == "application/problem+json"


def test_openapi_documents_problem_responses(client):
    schema = client.get("/openapi.json").json()
    responses = schema["paths"]["/v1/kinematics"]["post"]["responses"]
    assert "application/problem+json" in responses["422"]["content"]
    assert "Problem" in schema["components"]["schemas"]
