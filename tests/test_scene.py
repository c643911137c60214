"""POST /v1/scene, what the viewer draws: a DH arm's written URDF is its chain (pinocchio
parses it), a URDF robot's document is the one the planner reads, the closest approaches are
the verifier's minima, the commanded paths are the tasks', near-limit joints are marked, and
bad trajectories are 422s naming the field. The page and its assets are served."""

from __future__ import annotations

import copy
import math

import numpy as np
import pinocchio as pin
import pytest
from conftest import PANDA_MDH, STANFORD_DH, dh_description
from in_process import ready_client
from planning import example, run

import schemas
from service.app import app
from solver.catalog import catalog_chain
from solver.convert import workcell_from_schema
from solver.scene import NEAR_LIMIT, dh_urdf


@pytest.fixture(scope="module")
def client():
    with ready_client(app) as test_client:
        yield test_client


def _flange(model: pin.Model, frame: str, q: np.ndarray) -> pin.SE3:
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[model.getFrameId(frame, pin.BODY if frame == "flange" else pin.OP_FRAME)]


@pytest.mark.parametrize("name, rows, convention", [
    ("stanford", STANFORD_DH, "standard"), ("panda", PANDA_MDH, "modified"), ("puma560", None, None)])
def test_a_dh_arms_written_urdf_is_its_chain(name, rows, convention, rng):
    description = {"catalog": name} if rows is None else dh_description(rows, convention)
    workcell = workcell_from_schema(schemas.Workcell.model_validate({"robots": [
        {"name": "a", "description": description}, {"name": "b", "description": {"catalog": "ur5"}}]}))
    chain = workcell.arms[0].chain if rows is not None else catalog_chain(name)
    written = pin.buildModelFromXML(dh_urdf(chain, name))
    assert [written.names[j] for j in range(1, written.njoints)] == [j.name for j in chain.joints]
    for _ in range(5):
        q = rng.uniform(-1.0, 1.0, chain.dof)
        full = np.concatenate([q, np.zeros(workcell.dof - chain.dof)])
        expected = _flange(workcell.model, "a/flange", full)
        np.testing.assert_allclose(_flange(written, "flange", q).homogeneous, expected.homogeneous, atol=1e-12)


def _scene(client, body: dict, trajectory) -> dict:
    response = client.post("/v1/scene", json={"request": body, "trajectory": trajectory})
    assert response.status_code == 200, response.text
    return response.json()


def test_the_square_scene(client):
    body = example("square_two_ur5")
    trajectory = run(body)
    scene = _scene(client, body, trajectory.model_dump(mode="json"))
    assert [r["name"] for r in scene["robots"]] == ["left", "right"]
    left = scene["robots"][0]
    assert left["geometry"] == "urdf" and len(left["meshes"]) == 7
    # The document is the planner's: the chain, with the links fixed to it (ee_link).
    model = pin.buildModelFromXML(left["urdf"])
    assert [model.names[j] for j in range(1, model.njoints)] == [j["urdf_joint"] for j in left["joints"]]
    for mesh in left["meshes"].values():
        assert client.get("/" + mesh["url"]).status_code == 200
    # The commanded square: its corners are the waypoints, in tool 1's frame.
    (path,) = scene["commanded"]
    assert path["frame"] == "tool1" and path["type"] == "move"
    corners = np.array(path["positions"])[23::24]
    waypoints = np.array([[w["position"][k] for k in "xyz"] for w in body["tasks"][0]["waypoints"]])
    np.testing.assert_allclose(corners, waypoints, atol=1e-12)
    # The closest approach is the verifier's minimum over the returned samples.
    (closest,) = scene["closest"]
    assert closest["kind"] == "arm"
    assert closest["distance"] == pytest.approx(trajectory.metrics.min_arm_distance, abs=1e-9)
    a, b = (np.array(p) for p in closest["points"])
    assert np.linalg.norm(a - b) == pytest.approx(closest["distance"], abs=1e-9)
    workcell = workcell_from_schema(schemas.Workcell.model_validate(body["workcell"]))
    last = workcell.tool_poses(np.array(trajectory.points[-1].positions))
    for arm in (0, 1):
        np.testing.assert_allclose(scene["tool_paths"][arm][-1], last[arm].translation, atol=1e-12)


def test_the_screws_commanded_helix(client):
    body = example("screw_nut_bolt")
    trajectory = run(body)
    scene = _scene(client, body, trajectory.model_dump(mode="json"))
    screw = next(p for p in scene["commanded"] if p["type"] == "screw")
    task = body["tasks"][1]
    axis = np.array([task["axis"].get(k, 0.0) for k in "xyz"], dtype=float)
    axis /= np.linalg.norm(axis)
    point = np.array([task.get("point", {}).get(k, 0.0) for k in "xyz"])
    positions = np.array(screw["positions"])
    offsets = positions - point
    radial = offsets - np.outer(offsets @ axis, axis)
    np.testing.assert_allclose(np.linalg.norm(radial, axis=1), np.linalg.norm(radial[0]), atol=1e-12)
    advance = (positions[-1] - positions[0]) @ axis
    assert advance == pytest.approx(task["pitch"] * task["turns"], abs=1e-12)
    # Frames along it turn about the axis, turns x 2 pi in all (the last frame may fall short
    # of the end by less than one frame's spacing).
    x_axes = np.array([frame[0] for frame in screw["axes"]])
    flat = x_axes - np.outer(x_axes @ axis, axis)
    steps = [math.atan2(np.cross(u, v) @ axis, u @ v) for u, v in zip(flat[:-1], flat[1:])]
    spacing = max(abs(s) for s in steps)
    assert spacing < math.pi / 4
    assert abs(sum(steps)) == pytest.approx(2 * math.pi * task["turns"], abs=spacing)


def test_a_joint_near_its_limit_is_marked(client):
    body = example("square_two_ur5")
    workcell = workcell_from_schema(schemas.Workcell.model_validate(body["workcell"]))
    q = np.array(body["start"], dtype=float)
    near = q.copy()
    near[4] = workcell.upper[4] - 0.01  # within 5% of a 4 pi range
    points = [{"positions": x.tolist(), "time_from_start": t} for x, t in ((q, 0.0), (near, 0.5), (q, 1.0))]
    trajectory = {"joint_names": workcell.joint_names, "points": points, "segments": []}
    scene = _scene(client, body, trajectory)
    (mark,) = scene["limit_marks"]
    assert mark["joint"] == workcell.joint_names[4] and mark["side"] == "upper"
    assert mark["margin"] == pytest.approx(0.01) and mark["time"] == 0.5
    assert scene["near_limit"] == NEAR_LIMIT


def _problem_field(response) -> str:
    assert response.status_code == 422, response.text
    assert response.headers["content-type"].startswith("application/problem+json")
    return ".".join(str(part) for part in response.json()["errors"][0]["loc"][1:])


def test_bad_trajectories_are_422s_naming_the_field(client):
    body = example("square_two_ur5")
    good = run(body).model_dump(mode="json")
    cases = []
    renamed = copy.deepcopy(good)
    renamed["joint_names"][0] = "left/nothing"
    cases.append((renamed, "trajectory.joint_names"))
    short = copy.deepcopy(good)
    short["points"][3]["positions"] = short["points"][3]["positions"][:5]
    cases.append((short, "trajectory.points.3.positions"))
    backwards = copy.deepcopy(good)
    backwards["points"][2]["time_from_start"] = 99.0
    cases.append((backwards, "trajectory.points"))
    beyond = copy.deepcopy(good)
    beyond["segments"][0]["end_index"] = len(good["points"])
    cases.append((beyond, "trajectory.segments.0"))
    for trajectory, field in cases:
        assert _problem_field(client.post("/v1/scene", json={"request": body, "trajectory": trajectory})) == field
    short_start = {**body, "start": body["start"][:11]}
    assert _problem_field(client.post("/v1/scene", json={"request": short_start, "trajectory": good})) == "request.start"
    text = '{"request": %s, "trajectory": {"joint_names": [], "points": [{"positions": [NaN], "time_from_start": 0}]}}'
    import json
    response = client.post("/v1/scene", content=text % json.dumps(body), headers={"content-type": "application/json"})
    assert response.status_code == 422


def test_the_page_and_its_assets(client):
    page = client.get("/viewer")
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    assert 'src="viewer/assets/tandem-three.js"' in page.text
    for name, media in (("viewer.js", "text/javascript"), ("viewer.css", "text/css"),
                        ("tandem-three.js", "text/javascript")):
        response = client.get(f"/viewer/assets/{name}")
        assert response.status_code == 200 and response.headers["content-type"].startswith(media)
    assert client.get("/viewer/assets/entry.js").status_code == 404
    assert client.get("/viewer/meshes/../ur5_robot.urdf").status_code == 404
    assert client.get("/viewer/meshes/%2e%2e/ur5_robot.urdf").status_code == 404
    workcell = {"robots": [{"description": {"catalog": "ur5"}}, {"description": {"catalog": "puma560"}}]}
    scene = _scene(client, {"workcell": workcell, "tasks": [{"type": "approach", "target": {}}]}, None)
    assert scene["robots"][1]["geometry"] == "capsules" and len(scene["robots"][1]["capsules"]) == 6
    assert scene["commanded"] == [] and scene["closest"] == [] and math.isclose(len(scene["start"]), 12)
