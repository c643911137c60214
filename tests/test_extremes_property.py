"""Property: no request makes a 500 (issue 11, item 5). Requests are drawn two ways, both
with finite floats at extreme magnitudes (5e-324 .. 1.8e308, either sign):

- from the OpenAPI document's own request schema (a small JSON Schema walker below:
  hypothesis-jsonschema 0.23 does not run on this hypothesis), its number bounds ignored so
  the extremes the server must refuse are drawn too;
- from valid plans (the examples' workcell and each task type, a DH and a URDF arm) with a few
  numbers, or the numbers of one URDF attribute, replaced by extremes, so the extremes reach
  past validation into every field the solver reads.

Through the app in process (TestClient), derandomized, a bounded number of examples."""

from __future__ import annotations

import copy
import json
import math
import re
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from in_process import ready_client
from urdf_samples import arm_urdf

from service.app import create_app
from service.settings import Settings

ROOT = Path(__file__).resolve().parent.parent
EXTREMES = [5e-324, -5e-324, 2.2250738585072014e-308, 1e-300, 1e-12, 1e300, -1e300, 1e308, -1e308,
            1.7976931348623157e308, -1.7976931348623157e308, 0.0, -0.0, 1001.0, -1001.0]
extreme_floats = st.one_of(st.sampled_from(EXTREMES), st.floats(allow_nan=False, allow_infinity=False))


@pytest.fixture(scope="module")
def client():
    # Small plans only: a valid request with extreme values must answer quickly either way.
    app = create_app(Settings(deadline=10.0, max_steps=3000, max_path_length=5.0, log_level="warning"))
    with ready_client(app) as test_client:
        yield test_client


def from_schema(node: dict, components: dict) -> st.SearchStrategy:
    """Instances of a JSON Schema (the subset the app's OpenAPI document uses), every number an
    extreme float whatever its bounds, arrays of at most 3 items, short strings."""
    if "$ref" in node:
        name = node["$ref"].rsplit("/", 1)[-1]
        return st.deferred(lambda: from_schema(components[name], components))
    if "const" in node:
        return st.just(node["const"])
    if "enum" in node:
        return st.sampled_from(node["enum"])
    for key in ("oneOf", "anyOf"):
        if key in node:
            return st.one_of([from_schema(branch, components) for branch in node[key]])
    kind = node.get("type")
    if kind == "object" or "properties" in node:
        properties = node.get("properties", {})
        required = set(node.get("required", ()))
        fields = {name: from_schema(sub, components) for name, sub in properties.items()}
        optional = [name for name in properties if name not in required]
        return st.fixed_dictionaries(
            {name: fields[name] for name in properties if name in required},
            optional={name: fields[name] for name in optional},
        )
    if kind == "array":
        items = from_schema(node.get("items", {}), components)
        return st.lists(items, min_size=min(node.get("minItems", 0), 3), max_size=3)
    if kind == "string":
        if "pattern" in node:
            return st.from_regex(node["pattern"], fullmatch=True).filter(lambda s: len(s) <= 64)
        return st.text(max_size=20)
    if kind in ("number", "integer"):
        return extreme_floats if kind == "number" else st.integers(-(2**70), 2**70)
    if kind == "boolean":
        return st.booleans()
    if kind == "null":
        return st.none()
    return st.one_of(st.none(), st.booleans(), extreme_floats, st.text(max_size=5))


def assert_no_server_error(client, body) -> None:
    response = client.post("/v1/plan", content=json.dumps(body), headers={"content-type": "application/json"})
    assert response.status_code < 500 or response.status_code in (503, 504), (response.status_code, response.text[:2000], body)
    if response.status_code == 422:
        problem = response.json()
        assert response.headers["content-type"].startswith("application/problem+json")
        assert problem["errors"] and all(e["loc"][0] == "body" for e in problem["errors"]), problem


def test_requests_from_the_schema_with_extreme_numbers_make_no_500(client):
    components = client.get("/openapi.json").json()["components"]["schemas"]

    @settings(max_examples=150, derandomize=True, deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much])
    @given(from_schema(components["PlanRequest"], components))
    def check(body):
        assert_no_server_error(client, body)

    check()


def _square() -> dict:
    body = json.loads((ROOT / "examples" / "square_two_ur5.json").read_text())
    body["tasks"] = body["tasks"][:1]
    body["tasks"][0]["waypoints"] = body["tasks"][0]["waypoints"][:2]
    body["timing"] = {"sample_period": 0.02}
    return body


def _bases() -> list[dict]:
    square = _square()
    approach = copy.deepcopy(square)
    approach["tasks"] = [{"type": "approach", "target": {"position": {"x": 0.05, "z": 0.2}, "orientation": {"y": 1, "w": 0}},
                          "linear_speed": 0.2, "angular_speed": 0.5}]
    screw = copy.deepcopy(square)
    screw["tasks"] = [{"type": "screw", "axis": {"x": 0, "y": 0, "z": 1}, "point": {"x": 0.0, "y": 0.0, "z": 0.0},
                       "pitch": 0.002, "turns": 0.25, "angular_speed": 1.0, "linear_speed": 0.1}]
    screw["mode"] = "hqp"
    screw["secondary"] = {"joint_limit_avoidance": True, "obstacle_avoidance": True,
                          "absolute": [{"robot": 2, "type": "pointing", "axis": {"z": 1}, "world_axis": {"z": -1}}]}
    screw["workcell"]["obstacles"] = [{"type": "sphere", "center": {"x": 0.5, "y": 0.6, "z": 0.3}, "radius": 0.05},
                                      {"type": "box", "pose": {"position": {"x": 0.5, "y": -0.6}}, "size": {"x": 0.1, "y": 0.1, "z": 0.1}}]
    dh = copy.deepcopy(approach)
    dh["workcell"]["robots"][1]["description"] = {"dh": {"convention": "standard", "links": [
        {"a": a, "alpha": alpha, "d": d, "lower": -3.0, "upper": 3.0, "velocity": 2.0, "acceleration": 8.0}
        for a, alpha, d in [(0.0, 1.5708, 0.089159), (-0.425, 0.0, 0.0), (-0.39225, 0.0, 0.0),
                            (0.0, 1.5708, 0.10915), (0.0, -1.5708, 0.09465), (0.0, 0.0, 0.0823)]]}}
    dh["timing"]["limits"] = [{"joint": "left/elbow_joint", "velocity": 1.0, "acceleration": 5.0}]
    return [square, approach, screw, dh]


BASES = _bases()


def _number_paths(node, path=()):
    if isinstance(node, bool):
        return
    if isinstance(node, (int, float)):
        yield path
    elif isinstance(node, dict):
        for key, value in node.items():
            yield from _number_paths(value, path + (key,))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            yield from _number_paths(value, path + (index,))


def _set(body, path, value):
    for key in path[:-1]:
        body = body[key]
    body[path[-1]] = value


@st.composite
def valid_plans_with_extremes(draw):
    body = copy.deepcopy(draw(st.sampled_from(BASES)))
    paths = sorted(_number_paths(body))
    for path in draw(st.lists(st.sampled_from(paths), min_size=1, max_size=3, unique=True)):
        _set(body, path, draw(extreme_floats))
    return body


URDF_NUMBER = re.compile(r'(xyz|rpy|lower|upper|velocity|effort)="([^"]*)"')


@st.composite
def urdf_plans_with_extremes(draw):
    body = copy.deepcopy(BASES[1])
    xml = arm_urdf()
    sites = list(URDF_NUMBER.finditer(xml))
    site = draw(st.sampled_from(sites))
    count = len(site.group(2).split())
    values = draw(st.lists(st.one_of(extreme_floats, st.sampled_from([math.nan, math.inf, -math.inf])),
                           min_size=count, max_size=count))
    xml = xml[:site.start(2)] + " ".join(repr(v) for v in values) + xml[site.end(2):]
    body["workcell"]["robots"][1] = {"name": "custom", "description": {"urdf": {"xml": xml, "base_link": "base_link", "tip_link": "tip"}},
                                     "base": {"position": {"x": 1.0}, "orientation": {"z": 1, "w": 0}}}
    return body


@settings(max_examples=200, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(body=st.one_of(valid_plans_with_extremes(), urdf_plans_with_extremes()))
def test_valid_plans_with_extreme_numbers_make_no_500(client, body):
    assert_no_server_error(client, body)
