"""POST /v1/plan (pinv mode) through the app, and the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
from in_process import ready_client
from planning import EXAMPLES, example

from service.app import app
from service.cli import main as cli_main


@pytest.fixture(scope="module")
def client():
    with ready_client(app) as test_client:
        yield test_client


def test_plan_returns_the_api_trajectory(client):
    response = client.post("/v1/plan", json=example("square_two_ur5"))
    assert response.status_code == 200, response.text
    body = response.json()
    assert body["status"] == "succeeded" and body["mode"] == "pinv"
    assert len(body["joint_names"]) == 12 and body["joint_names"][0] == "left/shoulder_pan_joint"
    point = body["points"][0]
    assert set(point) == {"positions", "velocities", "accelerations", "time_from_start"}
    assert all(len(p["positions"]) == len(p["velocities"]) == len(p["accelerations"]) == 12 for p in body["points"])
    times = np.array([p["time_from_start"] for p in body["points"]])
    assert times[0] == 0.0 and np.all(np.diff(times) > 0)
    segment = body["segments"][0]
    assert segment == {**segment, "task": 0, "type": "move", "start_index": 0, "end_index": len(body["points"]) - 1, "converged": True}
    assert set(body["metrics"]) >= {"duration", "max_position_error", "max_orientation_error", "min_obstacle_distance",
                                    "min_arm_distance", "max_joint_limit_violation", "compute_time"}
    assert body["metrics"]["duration"] == pytest.approx(times[-1])


def test_unreachable_target_is_a_failed_trajectory_not_an_error(client):
    request = example("square_two_ur5")
    request["tasks"] = [{"type": "approach", "target": {"position": {"x": 0.0, "y": 0.0, "z": 4.0}}}]
    body = client.post("/v1/plan", json=request).json()
    assert body["status"] == "failed" and body["reason"].startswith("task 0 (approach)")


@pytest.mark.parametrize(
    ("change", "loc"),
    [
        (lambda r: r.update(start=r["start"][:11]), ["body", "start"]),
        (lambda r: r.update(tasks=[]), ["body", "tasks"]),
        (lambda r: r["tasks"][0].update(type="wiggle"), ["body", "tasks", 0]),
        (lambda r: r["tasks"][0].update(speed=1.0), ["body", "tasks", 0, "speed"]),
        (lambda r: r["tasks"][0]["waypoints"][0]["orientation"].update(x=0, y=0, z=0, w=0), ["body", "tasks", 0, "waypoints", 0, "orientation"]),
        (lambda r: r.update(tasks=[{"type": "screw", "axis": {"x": 0, "y": 0, "z": 0}, "pitch": 0.001, "turns": 1}]), ["body", "tasks", 0, "axis"]),
        (lambda r: r["secondary"].update(absolute=[{"robot": "middle", "type": "pointing", "axis": {"z": 1}, "world_axis": {"z": 1}}]), ["body", "secondary", "absolute", 0, "robot"]),
        (lambda r: r["secondary"].update(absolute=[{"robot": 1, "type": "pointing", "axis": {"z": 1}}]), ["body", "secondary", "absolute", 0, "world_axis"]),
        (lambda r: r.update(mode="qp"), ["body", "mode"]),
        (lambda r: r["timing"].update(sample_period=0.0), ["body", "timing", "sample_period"]),
    ],
)
def test_bad_plan_requests_are_422_naming_the_field(client, change, loc):
    request = example("square_two_ur5")
    change(request)
    response = client.post("/v1/plan", content=json.dumps(request), headers={"content-type": "application/json"})
    assert response.status_code == 422, response.text
    assert response.headers["content-type"] == "application/problem+json"
    assert any(e["loc"][: len(loc)] == loc for e in response.json()["errors"]), response.json()["errors"]


def test_cli_writes_the_trajectory_and_plots(tmp_path):
    output = tmp_path / "square.json"
    assert cli_main([str(EXAMPLES / "square_two_ur5.json"), "-o", str(output), "--plot", str(tmp_path / "plots")]) == 0
    trajectory = json.loads(output.read_text())
    assert trajectory["status"] == "succeeded"
    for name in ("relative_path.png", "world_path.png", "joints.png"):
        assert (tmp_path / "plots" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_hqp_plan_reports_levels_and_active_constraints(client):
    request = example("screw_nut_bolt")
    request["start"][11] = 1.5708
    request.update(mode="hqp", solver="daqp", secondary={})
    body = client.post("/v1/plan", json=request).json()
    assert body["status"] == "succeeded" and body["mode"] == "hqp"
    diagnostics = body["segments"][1]["diagnostics"]
    assert [level["name"] for level in diagnostics["levels"]] == ["relative"]
    assert any(c["name"] == "right/wrist_3_joint position upper" for c in diagnostics["active_constraints"])


def test_compare_returns_both_trajectories_and_a_table(client):
    request = example("screw_nut_bolt")
    request["start"][11] = 1.5708
    request["secondary"] = {}
    response = client.post("/v1/compare", json=request)
    assert response.status_code == 200, response.text
    body = response.json()
    assert body["pinv"]["mode"] == "pinv" and body["hqp"]["mode"] == "hqp"
    table = {row["metric"]: row for row in body["table"]}
    assert {"task_position_error", "max_joint_limit_violation", "min_obstacle_distance", "min_arm_distance",
            "joint_path_length", "duration", "compute_time"} <= set(table)
    assert table["max_joint_limit_violation"]["pinv"] > 1.5 and table["max_joint_limit_violation"]["hqp"] == 0.0


def test_unknown_joint_in_a_limit_override_is_a_422(client):
    request = example("square_two_ur5")
    request["timing"] = {"limits": [{"joint": "left/elbow", "velocity": 1.0}]}
    response = client.post("/v1/plan", json=request)
    assert response.status_code == 422
    assert response.json()["errors"][0]["loc"] == ["body", "timing", "limits", 0, "joint"]


def test_zero_limit_is_a_422(client):
    request = example("square_two_ur5")
    request["timing"] = {"limits": [{"joint": "left/elbow_joint", "velocity": 0.0}]}
    response = client.post("/v1/plan", json=request)
    assert response.status_code == 422
    assert response.json()["errors"][0]["loc"][:5] == ["body", "timing", "limits", 0, "velocity"]
