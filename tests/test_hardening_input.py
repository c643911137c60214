"""Hostile input against a live server (issue 11, items 1, 2 and 5): a URDF thousands of joints
deep, a URDF with thousands of joints off the chain, and finite extremes. Each is a 422
problem naming the field, or a fast 200, and the process survives with its memory in bounds."""

from __future__ import annotations

import copy
import json
import time
from pathlib import Path

import httpx
import pytest

from live_server import live_server
from urdf_samples import arm_urdf, deep_urdf

ROOT = Path(__file__).resolve().parent.parent
def urdf_robot(xml: str, tip: str = "tip") -> dict:
    return {"name": "custom", "description": {"urdf": {"xml": xml, "base_link": "base_link", "tip_link": tip}},
            "base": {"position": {"x": 1.0}}}


def ur5(name: str = "left") -> dict:
    return {"name": name, "description": {"catalog": "ur5"}}


def kinematics_body(second: dict) -> dict:
    return {"workcell": {"robots": [ur5(), second]}}


def square() -> dict:
    body = json.loads((ROOT / "examples" / "square_two_ur5.json").read_text())
    body["tasks"] = body["tasks"][:1]
    return body


URDF_XML = ["body", "workcell", "robots", 1, "description", "urdf", "xml"]


def assert_problem(response: httpx.Response, loc: list, words: str = "") -> None:
    assert response.status_code == 422, response.text[:500]
    assert response.headers["content-type"].startswith("application/problem+json")
    errors = response.json()["errors"]
    # A union adds its member's name after the field (link_radius, "constrained-float").
    assert any(e["loc"][:len(loc)] == loc and words in e["msg"] for e in errors), errors


@pytest.fixture(scope="module")
def server():
    """Default caps."""
    with live_server(deadline="20") as running:
        yield running


@pytest.fixture(scope="module")
def server_with_joint_caps_raised():
    """Joint and link caps far above the documents here, so the depth cap and the reduction
    to the chain are what meet them."""
    with live_server(deadline="20", urdf_max_joints="20000", urdf_max_links="20000") as running:
        yield running


def test_4000_nested_joints_are_a_422_and_the_process_survives(server):
    xml = deep_urdf(4000)
    for path, body in (("/v1/kinematics", kinematics_body(urdf_robot(xml))),
                       ("/v1/plan", {**square(), "workcell": {"robots": [ur5(), urdf_robot(xml)]}})):
        response = httpx.post(server.url + path, json=body, timeout=30)
        assert_problem(response, URDF_XML, "joints")
    assert server.alive() and httpx.get(server.url + "/healthz", timeout=5).status_code == 200


def test_depth_cap_holds_when_the_joint_caps_allow_4000(server_with_joint_caps_raised):
    server = server_with_joint_caps_raised
    response = httpx.post(server.url + "/v1/kinematics", json=kinematics_body(urdf_robot(deep_urdf(4000))), timeout=30)
    assert_problem(response, URDF_XML, "deep")
    assert server.alive() and httpx.get(server.url + "/healthz", timeout=5).status_code == 200


def test_5000_joints_off_the_chain_cost_next_to_nothing(server_with_joint_caps_raised):
    server = server_with_joint_caps_raised
    xml = arm_urdf(off_chain_joints=5000)
    # The kinematics workers start at their pool's first request: started first (whatever ran
    # before in this module), so that a new process's pages are not counted as the request's.
    assert httpx.post(server.url + "/v1/kinematics", json=kinematics_body(ur5("right")), timeout=30).status_code == 200
    before = server.status_kb("VmHWM")
    started = time.perf_counter()
    response = httpx.post(server.url + "/v1/kinematics", json=kinematics_body(urdf_robot(xml)), timeout=30)
    seconds = time.perf_counter() - started
    peak = server.status_kb("VmHWM")
    print(f"5000 off-chain joints ({len(xml)} bytes): {response.status_code} in {seconds:.2f} s, "
          f"peak RSS (server and workers) {before / 1024:.0f} -> {peak / 1024:.0f} MB")
    assert response.status_code == 200, response.text[:500]
    assert len(response.json()["joint_names"]) == 12  # the chain's 6, not 5006
    assert seconds < 5.0
    assert peak - before < 200 * 1024  # kB: was 5.4 GB when every joint went into the model
    plan = {"workcell": {"robots": [ur5(), urdf_robot(xml)]},
            "tasks": [{"type": "screw", "axis": {"z": 1}, "pitch": 0.0, "turns": 0.05}], "timing": {"sample_period": 0.02}}
    started = time.perf_counter()
    response = httpx.post(server.url + "/v1/plan", json=plan, timeout=30)
    seconds = time.perf_counter() - started
    print(f"the same URDF in a plan: {response.status_code} in {seconds:.2f} s, peak RSS (server and workers) {server.status_kb('VmHWM') / 1024:.0f} MB")
    assert response.status_code == 200 and response.json()["status"] in ("succeeded", "failed"), response.text[:500]
    assert server.status_kb("VmHWM") - before < 200 * 1024
    assert server.alive()


def test_5000_joints_are_a_422_under_the_default_cap(server):
    response = httpx.post(server.url + "/v1/kinematics", json=kinematics_body(urdf_robot(arm_urdf(5000))), timeout=30)
    assert_problem(response, URDF_XML, "5006 joints; the limit is 1000")


def _plan_with(change) -> dict:
    body = copy.deepcopy(square())
    change(body)
    return body


def _urdf_second(xml: str):
    return lambda b: b["workcell"]["robots"].__setitem__(1, urdf_robot(xml))


def _task(**fields):
    return lambda b: b["tasks"].__setitem__(0, fields)


ROBOT = ["body", "workcell", "robots"]
EXTREMES = {
    "URDF axis 0 0 0": (_urdf_second(arm_urdf(axis="0 0 0")), URDF_XML, "is zero"),
    "URDF NaN origin": (_urdf_second(arm_urdf(origin="nan 0 0.1")), URDF_XML, "finite"),
    "URDF 1e400 limit": (_urdf_second(arm_urdf(upper="1e400")), URDF_XML, "finite"),
    "URDF origin 1e300": (_urdf_second(arm_urdf(origin="1e300 0 0")), URDF_XML, "out of bounds"),
    "base at +1e308": (lambda b: b["workcell"]["robots"][0].update(base={"position": {"x": 1e308}}),
                       ROBOT + [0, "base", "position", "x"], "less than or equal to 1000"),
    "base at -1e308": (lambda b: b["workcell"]["robots"][1]["base"]["position"].update(y=-1e308),
                       ROBOT + [1, "base", "position", "y"], "greater than or equal to -1000"),
    "linear speed 5e-324": (lambda b: b["tasks"][0].update(linear_speed=5e-324), ["body", "tasks", 0, "linear_speed"], "greater than"),
    "angular speed 5e-324": (lambda b: b["tasks"][0].update(angular_speed=5e-324), ["body", "tasks", 0, "angular_speed"], "greater than"),
    "screw point 1e300": (_task(type="screw", axis={"z": 1}, point={"x": 1e300}, pitch=0.001, turns=1),
                          ["body", "tasks", 0, "point", "x"], "less than"),
    "screw speed 5e-324": (_task(type="screw", axis={"z": 1}, pitch=0.001, turns=1, angular_speed=5e-324),
                           ["body", "tasks", 0, "angular_speed"], "greater than"),
    "approach target 1e300": (_task(type="approach", target={"position": {"z": 1e300}}),
                              ["body", "tasks", 0, "target", "position", "z"], "less than"),
    "start at 1e300": (lambda b: b["start"].__setitem__(0, 1e300), ["body", "start", 0], "less than"),
    "velocity scale 5e-324": (lambda b: b["timing"].update(velocity_scale=5e-324), ["body", "timing", "velocity_scale"], "greater than"),
    "DH length 1e300": (lambda b: b["workcell"]["robots"].__setitem__(1, {"name": "dh", "description": {"dh": {
        "convention": "standard", "links": [{"a": 1e300, "alpha": 0, "d": 0.1, "lower": -1, "upper": 1,
                                             "velocity": 1, "acceleration": 1}]}}}),
        ROBOT + [1, "description", "dh", "links", 0, "a"], "less than"),
    "DH velocity 5e-324": (lambda b: b["workcell"]["robots"].__setitem__(1, {"name": "dh", "description": {"dh": {
        "convention": "standard", "links": [{"a": 0.1, "alpha": 0, "d": 0.1, "lower": -1, "upper": 1,
                                             "velocity": 5e-324, "acceleration": 1}]}}}),
        ROBOT + [1, "description", "dh", "links", 0, "velocity"], "greater than"),
    "DH joint range 2e-298": (lambda b: b["workcell"]["robots"].__setitem__(1, {"name": "dh", "description": {"dh": {
        "convention": "standard", "links": [{"a": 0.1, "alpha": 0, "d": 0.1, "lower": 0.0, "upper": 2e-298,
                                             "velocity": 1, "acceleration": 1}]}}}),
        ROBOT + [1, "description", "dh", "links", 0], "upper must exceed lower by at least"),
    "link radius 1e300": (lambda b: b["workcell"]["robots"][0].update(link_radius=1e300), ROBOT + [0, "link_radius"], "less than"),
    "sphere radius 1e300": (lambda b: b["workcell"].update(obstacles=[{"type": "sphere", "center": {}, "radius": 1e300}]),
                            ["body", "workcell", "obstacles", 0, "sphere", "radius"], "less than"),
}


@pytest.mark.parametrize("case", list(EXTREMES))
def test_extremes_are_a_422_naming_the_field(server, case):
    change, loc, words = EXTREMES[case]
    response = httpx.post(server.url + "/v1/plan", json=_plan_with(change), timeout=30)
    assert_problem(response, loc, words)


def test_server_survived_the_extremes(server):
    assert server.alive() and httpx.get(server.url + "/healthz", timeout=5).status_code == 200
