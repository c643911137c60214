"""Schemathesis hooks for tests/test_schemathesis.py (SCHEMATHESIS_HOOKS=schemathesis_hooks).

The OpenAPI document states every constraint JSON Schema can state; a few of the server's
rules relate two fields, or a field to a model, and no schema can say them. For positive
(schema-conforming) cases only, `map_case` makes generated bodies keep those rules, and keeps
plans small so that a run stays bounded. Negative cases are left as drawn. What it changes:

cross-field rules the schema cannot state
- `start` / `positions`: when given, exactly N values (N from the chosen descriptions);
- a DH row: upper - lower at least 1e-3;
- a URDF description: its `xml` is a small real 6-joint arm (a URDF's validity is not JSON
  Schema), `base_link` / `tip_link` its links, a per-joint `acceleration` list 6 long, no
  `meshes` (it names none); `collision: "urdf"` only on a catalog URDF robot (the others
  have no <collision> elements); a held part's mesh is a real (tetrahedron) STL;
- `link_radius` as a list: one per link; the two robot names differ;
- `workcell.model` (one robot with two tips) a real two-tip URDF (a waist, two 6-joint arms);
  exactly one of `robots` / `model` (null is neither);
- `timing.limits[].joint` and `secondary.absolute[].robot` name joints / robots that exist;
  `timing.jerk_limits` one value or one per joint;
- a numeric `secondary.self_clearance` / `arm_clearance` 0 m (a clearance larger than the
  bodies can ever be apart is a 422 naming the field: 999 m between two UR5 links);
  `workcell.allowed_collisions` entries name bodies that exist (the first robot's gripper);

size (the run must stay within minutes on 2 cores)
- at most 2 tasks and 2 waypoints; task positions scaled into 0.3 m, robot bases and tools into
  1 m, DH lengths into 1 m, start values and DH joint limits into 3 rad (from the 1 km /
  1000 rad bounds); screws
  at most half a turn;
- speeds at least 0.05 m/s and 0.2 rad/s; `sample_period` at least 0.02 s; scales at least 0.2;
  joint velocity limits at least 0.5, accelerations at least 1 (DH rows, URDF, overrides),
  jerks at least 50;
  at most 7 DH rows an arm; at most 2 obstacles, their positions and sizes scaled into 1 m.

`after_call` counts responses per operation, generation mode and status into
$TANDEM_SCHEMATHESIS_COUNTS (JSON), and appends positive cases' 4xx / 5xx answers to
$TANDEM_SCHEMATHESIS_REJECTED.
"""

from __future__ import annotations

import json
import os
import sys
from collections import Counter
from pathlib import Path

import schemathesis
from schemathesis import GenerationMode

sys.path.insert(0, str(Path(__file__).resolve().parent))
from urdf_samples import arm_urdf  # noqa: E402

CATALOG_JOINTS = {"ur5": ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"],
                  "panda": [f"panda_joint{i}" for i in range(1, 8)],
                  "puma560": [f"joint{i}" for i in range(1, 7)]}
ARM_URDF = arm_urdf()


def _tetrahedron_stl() -> str:
    """A 1 cm tetrahedron as a binary STL, base64."""
    import base64
    import struct

    v = [(0, 0, 0), (0.01, 0, 0), (0, 0.01, 0), (0, 0, 0.01)]
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    data = b"\0" * 80 + struct.pack("<I", len(faces))
    for face in faces:
        data += struct.pack("<3f", 0, 0, 0) + b"".join(struct.pack("<3f", *v[i]) for i in face) + b"\0\0"
    return base64.b64encode(data).decode()


TETRAHEDRON_STL = _tetrahedron_stl()
SAMPLE_SRDF = '<robot name="arm"><disable_collisions link1="a0" link2="a1" reason="Adjacent"/></robot>'
ARM_JOINTS = [f"j{i}" for i in range(6)]
BODY_OPERATIONS = {"/v1/plan", "/v1/compare", "/v1/kinematics", "/v1/scene", "/v1/jobs"}
COUNTS: Counter = Counter()


def _joint_names(robot: dict) -> list[str]:
    description = robot.get("description") or {}
    if "catalog" in description:
        return CATALOG_JOINTS[description["catalog"]]
    if "dh" in description:
        return [f"joint{i + 1}" for i in range(len(description["dh"]["links"]))]
    return ARM_JOINTS


def _fix_robot(robot: dict) -> None:
    description = robot.get("description") or {}
    if "dh" in description:
        description["dh"]["links"] = description["dh"]["links"][:7]
        for link in description["dh"]["links"]:
            link["velocity"], link["acceleration"] = max(link["velocity"], 0.5), max(link["acceleration"], 1.0)
            link["a"], link["d"] = link["a"] / 1000.0, link["d"] / 1000.0
            low, high = sorted((link["lower"] / 1000.0 * 3.0, link["upper"] / 1000.0 * 3.0))
            if high - low < 1e-3:  # schemas.bounds.MIN_JOINT_RANGE
                low, high = (low - 1.0, high) if high > 0 else (low, high + 1.0)
            link["lower"], link["upper"] = low, high
    if "urdf" in description:
        urdf = description["urdf"]
        urdf.update(xml=ARM_URDF, base_link="base_link", tip_link="tip")
        urdf.pop("meshes", None)  # the sample arm names no mesh
        acceleration = urdf.get("acceleration")
        if isinstance(acceleration, list):
            urdf["acceleration"] = [max(a, 1.0) for a in (acceleration * 6)[:6]] or None
        elif acceleration is not None:
            urdf["acceleration"] = max(acceleration, 1.0)
    if robot.get("collision") == "urdf" and "urdf" not in description and description.get("catalog") not in ("ur5", "panda"):
        robot["collision"] = "auto"  # 'urdf' needs <collision> elements (the sample arm has none)
    if robot.get("collision") == "urdf" and "urdf" in description:
        robot["collision"] = "auto"
    if robot.get("srdf") is not None:  # a readable SRDF; its pair names no body here (skipped)
        robot["srdf"] = SAMPLE_SRDF
    tool = robot.get("tool") or {}
    if tool.get("geometry"):  # a part's mesh must be a real file: a small STL stands in
        for part in tool["geometry"]:
            if part.get("type") == "mesh":
                part.update(data=TETRAHEDRON_STL, format="stl")
    radius = robot.get("link_radius")
    if isinstance(radius, list):
        dof = len(_joint_names(robot))
        robot["link_radius"] = (radius * dof)[:dof] or 0.05


def _fit(values: list, count: int) -> list:
    return (list(values) + [0.0] * count)[:count]


def _scale_positions(node, reach: float) -> None:
    """Positions and points below node, scaled from the 1 km bound into `reach` (sign kept)."""
    if isinstance(node, dict):
        for key, value in node.items():
            if key in ("position", "point") and isinstance(value, dict):
                for axis in ("x", "y", "z"):
                    if axis in value:
                        value[axis] = value[axis] * reach / 1000.0
            else:
                _scale_positions(value, reach)
    elif isinstance(node, list):
        for item in node:
            _scale_positions(item, reach)


def _small_task(task: dict) -> None:
    _scale_positions(task, 0.3)
    if "waypoints" in task:
        task["waypoints"] = task["waypoints"][:2]
    if "turns" in task:
        task["turns"] = max(min(task["turns"], 0.5), -0.5) or 0.1
    if "linear_speed" in task:
        task["linear_speed"] = max(task["linear_speed"], 0.05)
    if "angular_speed" in task:
        task["angular_speed"] = max(task["angular_speed"], 0.2)


def _fix_absolute(constraint: dict, names: list[str]) -> None:
    if isinstance(constraint.get("robot"), str) and constraint["robot"] not in names:
        constraint["robot"] = 1


SHARED_MODEL_URDF = (
    '<robot name="two_tips"><link name="base_link"/><link name="torso"/>'
    '<joint name="waist" type="revolute"><parent link="base_link"/><child link="torso"/>'
    '<axis xyz="0 0 1"/><limit lower="-2" upper="2" velocity="1" effort="1"/></joint>'
    + "".join(
        f'<link name="{side}{k}"/><joint name="{side}_j{k}" type="revolute">'
        f'<parent link="{"torso" if k == 0 else f"{side}{k - 1}"}"/><child link="{side}{k}"/>'
        f'<origin xyz="{"0 %s 0.2" % y if k == 0 else "0.2 0 0"}" rpy="0 0.3 0"/>'
        f'<axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="2" effort="1"/></joint>'
        for side, y in (("l", 0.3), ("r", -0.3))
        for k in range(6)
    )
    + "</robot>"
)


def _fix_model(workcell: dict) -> list[str]:
    """A generated one-model workcell: a real two-tip URDF (a waist, two 6-joint arms) in
    place of the drawn one, its tips, no robots beside it; its joint names."""
    workcell.pop("robots", None)
    model = workcell["model"]
    model["description"] = {"urdf": {"xml": SHARED_MODEL_URDF, "base_link": "base_link"}}
    arms = model.get("arms") or []
    for k, arm in enumerate(arms[:2]):
        arm["name"], arm["tip_link"] = ("left", "l5") if k == 0 else ("right", "r5")
        _scale_positions({"tool": arm.get("tool")}, 1.0)
        if isinstance(arm.get("tool"), dict):
            arm["tool"].pop("geometry", None)
    _scale_positions({"base": model.get("base")}, 1.0)
    return ["shared/waist"] + [f"{arm}/{s}_j{k}" for arm, s in (("left", "l"), ("right", "r")) for k in range(6)]


def _fix(body: dict, path: str) -> list[str]:
    """Fixes the body in place; the workcell's joint names."""
    if path == "/v1/scene":
        _fix_scene(body)
        return []
    joints = _fix_workcell(body, path)
    timing = body.get("timing")
    if isinstance(timing, dict) and timing.get("ros2_joint_names"):
        # one renamed joint, named as none of the others (the keys must be joints)
        timing["ros2_joint_names"] = {joints[0]: "renamed/joint"} if joints else {}
    return joints


def _fix_jerk_limits(timing: dict, count: int) -> None:
    """timing.jerk_limits: one value or one per joint, each at least 50 rad/s^3."""
    jerk = timing.get("jerk_limits")
    if isinstance(jerk, list):
        timing["jerk_limits"] = [max(x, 50.0) for x in (jerk[:1] if len(jerk) != count else jerk)]
    elif jerk is not None:
        timing["jerk_limits"] = max(jerk, 50.0)


def _fix_workcell(body: dict, path: str) -> list[str]:
    workcell = body.get("workcell", {})
    for key in ("robots", "model"):  # null says nothing: the other one decides
        if key in workcell and workcell[key] is None:
            del workcell[key]
    if "robots" in workcell and "model" in workcell:
        del workcell["model"]
    if "robots" not in workcell and "model" not in workcell:
        workcell["robots"] = [{"description": {"catalog": "ur5"}}, {"description": {"catalog": "ur5"}}]
    if "model" in workcell:
        joints = _fix_model(body["workcell"])
        key = "positions" if path == "/v1/kinematics" else "start"
        if body.get(key) is not None:
            body[key] = [q / 1000.0 * 3.0 for q in _fit(body[key], len(joints))]
        if path != "/v1/kinematics":
            body["tasks"] = body["tasks"][:2]
            for task in body["tasks"]:
                _small_task(task)
            body["workcell"]["allowed_collisions"] = []
            for override in (body.get("timing") or {}).get("limits") or []:
                override["joint"] = joints[0]
            _fix_jerk_limits(body.get("timing") or {}, len(joints))
            for constraint in (body.get("secondary") or {}).get("absolute") or []:
                _fix_absolute(constraint, ["left", "right"])
            _keepable_clearances(body.get("secondary") or {})
        return joints
    robots = body.get("workcell", {}).get("robots", [])
    for robot in robots:
        _fix_robot(robot)
        _scale_positions({key: robot.get(key) for key in ("base", "tool")}, 1.0)
    if len(robots) == 2 and robots[0].get("name") is not None and robots[0].get("name") == robots[1].get("name"):
        robots[1]["name"] = (robots[1]["name"] + "_2")[-64:]
    names = [robot.get("name") or f"robot{i + 1}" for i, robot in enumerate(robots)]
    joints = [f"{name}/{joint}" for name, robot in zip(names, robots) for joint in _joint_names(robot)]
    key = "positions" if path == "/v1/kinematics" else "start"
    if body.get(key) is not None:
        body[key] = [q / 1000.0 * 3.0 for q in _fit(body[key], len(joints))]
    if path == "/v1/kinematics":
        return joints
    body["tasks"] = body["tasks"][:2]
    for task in body["tasks"]:
        _small_task(task)
    workcell = body["workcell"]
    if workcell.get("allowed_collisions"):
        workcell["allowed_collisions"] = [[f"{names[0]}/gripper"] * 2] * min(len(workcell["allowed_collisions"]), 4)
    if "obstacles" in workcell:
        workcell["obstacles"] = workcell["obstacles"][:2]
        for obstacle in workcell["obstacles"]:
            _scale_positions(obstacle, 1.0)
            for key in ("a", "b", "center"):
                if isinstance(obstacle.get(key), dict):
                    _scale_positions({"position": obstacle[key]}, 1.0)
            if "radius" in obstacle:
                obstacle["radius"] = max(obstacle["radius"] / 1000.0, 1e-3)
            if isinstance(obstacle.get("size"), dict):
                size = obstacle["size"]
                for axis in ("x", "y", "z"):
                    if axis in size:
                        size[axis] = max(size[axis] / 1000.0, 1e-3)
    timing = body.get("timing") or {}
    if "sample_period" in timing:
        timing["sample_period"] = max(timing["sample_period"], 0.02)
    for scale in ("velocity_scale", "acceleration_scale"):
        if scale in timing:
            timing[scale] = max(timing[scale], 0.2)
    for override in timing.get("limits") or []:
        override["joint"] = joints[0]
        for limit, floor in (("velocity", 0.5), ("acceleration", 1.0), ("jerk", 50.0)):
            if override.get(limit) is not None:
                override[limit] = max(override[limit], floor)
    _fix_jerk_limits(timing, len(joints))
    secondary = body.get("secondary") or {}
    for constraint in secondary.get("absolute") or []:
        _fix_absolute(constraint, names)
    _keepable_clearances(secondary)
    return joints


def _keepable_clearances(secondary: dict) -> None:
    """Numeric self and arm clearances 0 m: what any arm (a shared model's too) can keep."""
    for name in ("self_clearance", "arm_clearance"):
        clearance = secondary.get(name)
        if isinstance(clearance, (int, float)) and not isinstance(clearance, bool):
            secondary[name] = 0.0


def _fix_scene(body: dict) -> None:
    """A scene request: its plan request fixed as a plan's; its trajectory (if any) made to
    fit that workcell: its joints, times that do not decrease, segments within its points."""
    joints = _fix(body["request"], "/v1/plan")
    trajectory = body.get("trajectory")
    if not isinstance(trajectory, dict):
        return
    trajectory["joint_names"] = joints
    points = trajectory["points"][:4]
    for k, point in enumerate(points):
        point["positions"] = [q / 1000.0 * 3.0 for q in _fit(point["positions"], len(joints))]
        for key in ("velocities", "accelerations"):
            if key in point:
                point[key] = _fit(point[key], len(joints)) if point[key] else []
        point["time_from_start"] = 0.1 * k
    trajectory["points"] = points
    tasks = len(body["request"]["tasks"])
    kept = min(4, tasks + 1)  # a segment per task and one recovery at most
    for segment in trajectory.get("segments", [])[:kept]:
        segment["start_index"] = min(segment["start_index"], len(points) - 1)
        segment["end_index"] = min(max(segment["end_index"], segment["start_index"]), len(points) - 1)
        segment["task"] = min(segment["task"], tasks - 1)
    trajectory["segments"] = trajectory.get("segments", [])[:kept]


@schemathesis.hook
def map_case(ctx, case):
    meta = case.meta
    if (meta is not None and meta.generation.mode == GenerationMode.POSITIVE
            and case.operation.path in BODY_OPERATIONS and isinstance(case.body, dict)):
        try:
            _fix(case.body, case.operation.path)
        except (KeyError, TypeError, AttributeError, IndexError):
            pass  # a shape the fixes do not know: sent as drawn
    return case


@schemathesis.hook
def after_call(ctx, case, response):
    mode = case.meta.generation.mode.value if case.meta is not None else "unknown"
    COUNTS[f"{case.method} {case.operation.path} {mode} {response.status_code}"] += 1
    target = os.environ.get("TANDEM_SCHEMATHESIS_COUNTS")
    if target:
        Path(target).write_text(json.dumps(COUNTS, sort_keys=True))
    rejected = os.environ.get("TANDEM_SCHEMATHESIS_REJECTED")
    if rejected and mode == "positive" and response.status_code >= 400:
        with open(rejected, "a") as out:
            out.write(json.dumps({"path": case.operation.path, "status": response.status_code,
                                  "response": response.text[:1000],
                                  "body": case.body if isinstance(case.body, (dict, list)) else None}) + "\n")


@schemathesis.hook
def before_load_schema(ctx, raw_schema):
    """The operations' examples left out: the coverage phase would vary the full example plans
    (seconds each, hundreds of them). tests/test_api_docs.py validates the examples."""
    for operations in raw_schema.get("paths", {}).values():
        for operation in operations.values():
            for content in operation.get("requestBody", {}).get("content", {}).values():
                content.pop("examples", None)
            for parameter in operation.get("parameters", []):
                parameter.pop("examples", None)
