"""Shared fixtures: real robot models from example-robot-data and workcell builders."""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest

import schemas
from solver.convert import workcell_from_schema

# Services started by the tests (in process or live) keep their jobs in memory, not in the
# user's state directory; the jobs' own tests give a file.
os.environ.setdefault("TANDEM_JOBS_DB", ":memory:")


# The slowest files first (an idle pass on 2 cores, --durations): `make test` runs
# `--dist loadfile --no-loadscope-reorder`, so xdist hands the files out in this order and the
# longest ones do not start last and run alone at the end. In random order (make test-stress,
# pytest-randomly) the order is left to it.
SLOWEST_FIRST = (
    "test_schemathesis.py", "test_viewer_browser.py", "test_hardening_service.py", "test_verify.py",
    "test_jobs.py", "test_extremes_property.py", "test_deadline_live.py", "test_repeatable.py",
    "test_sweep.py", "test_cli.py", "test_warmup.py", "test_failure_causes.py",
    "test_tutorial_pandas.py", "test_self_clearance.py", "test_api_docs.py", "test_golden.py",
    "test_geometry.py",
)


def pytest_collection_modifyitems(config, items):
    if config.pluginmanager.hasplugin("randomly"):
        return
    rank = {name: k for k, name in enumerate(SLOWEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: the rest as collected


def example_robot_data_dir() -> Path:
    for entry in sys.path:
        candidate = Path(entry) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if candidate.is_dir():
            return candidate
    raise RuntimeError("example-robot-data is not installed (it is a test dependency)")


def erd_urdf(relative: str) -> str:
    return (example_robot_data_dir() / relative).read_text()


UR5_URDF = "ur_description/urdf/ur5_robot.urdf"
PANDA_URDF = "panda_description/urdf/panda.urdf"
KINOVA_URDF = "kinova_description/robots/kinova.urdf"

# UR5 in standard DH (Universal Robots' published parameters).
UR5_DH = [
    (0.0, math.pi / 2, 0.089159),
    (-0.425, 0.0, 0.0),
    (-0.39225, 0.0, 0.0),
    (0.0, math.pi / 2, 0.10915),
    (0.0, -math.pi / 2, 0.09465),
    (0.0, 0.0, 0.0823),
]
# Panda in modified DH (Franka's documentation); the flange is 0.107 m along the last z.
PANDA_MDH = [
    (0.0, 0.0, 0.333),
    (0.0, -math.pi / 2, 0.0),
    (0.0, math.pi / 2, 0.316),
    (0.0825, math.pi / 2, 0.0),
    (-0.0825, -math.pi / 2, 0.384),
    (0.0, math.pi / 2, 0.0),
    (0.088, math.pi / 2, 0.0),
]
PANDA_FLANGE = 0.107
# Stanford arm (Corke's Robotics Toolbox), standard DH; joint 3 is prismatic.
STANFORD_DH = [
    (0.0, -math.pi / 2, 0.412, "revolute"),
    (0.0, math.pi / 2, 0.154, "revolute"),
    (0.0, 0.0, 0.0, "prismatic"),
    (0.0, -math.pi / 2, 0.0, "revolute"),
    (0.0, math.pi / 2, 0.0, "revolute"),
    (0.0, 0.0, 0.263, "revolute"),
]


def dh_description(rows, convention: str) -> dict:
    links = []
    for row in rows:
        a, alpha, d = row[:3]
        kind = row[3] if len(row) > 3 else "revolute"
        lower, upper = (-0.3, 0.6) if kind == "prismatic" else (-3.0, 3.0)
        links.append({"a": a, "alpha": alpha, "d": d, "joint_type": kind, "lower": lower,
                      "upper": upper, "velocity": 2.0, "acceleration": 5.0})
    return {"dh": {"convention": convention, "links": links}}


def urdf_description(relative: str, base_link: str, tip_link: str) -> dict:
    return {"urdf": {"xml": erd_urdf(relative), "base_link": base_link, "tip_link": tip_link}}


def pose(x=0.0, y=0.0, z=0.0, rx=0.0, ry=0.0, rz=0.0) -> dict:
    """A Pose from a position and roll-pitch-yaw (radians)."""
    import pinocchio as pin

    qx, qy, qz, qw = pin.Quaternion(pin.rpy.rpyToMatrix(rx, ry, rz)).coeffs()
    return {"position": {"x": x, "y": y, "z": z}, "orientation": {"x": qx, "y": qy, "z": qz, "w": qw}}


def robot(name: str, description: dict, base: dict | None = None, tool: dict | None = None) -> dict:
    out = {"name": name, "description": description}
    if base:
        out["base"] = base
    if tool:
        out["tool"] = tool
    return out


def two_ur5_workcell_dict() -> dict:
    """Two UR5s facing each other 1.2 m apart, each holding a part 10 cm past its flange."""
    tool = pose(z=0.1, rx=0.2)
    return {"robots": [
        robot("left", {"catalog": "ur5"}, pose(), tool),
        robot("right", urdf_description(UR5_URDF, "base_link", "tool0"), pose(x=1.2, y=0.1, rz=math.pi), tool),
    ]}


def build(workcell: dict):
    return workcell_from_schema(schemas.Workcell.model_validate(workcell))


def random_positions(workcell, rng: np.random.Generator) -> np.ndarray:
    lower = np.where(np.isfinite(workcell.lower), workcell.lower, -math.pi)
    upper = np.where(np.isfinite(workcell.upper), workcell.upper, math.pi)
    return rng.uniform(lower, upper)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261214)


def coal_distance(workcell, body_a, body_b, q) -> float:
    """Two clearance bodies' distance at q, asked of coal directly on their placements (world
    for an obstacle), independently of solver.clearance's evaluation."""
    import coal
    import pinocchio as pin

    pin.forwardKinematics(workcell.model, workcell.data, q)

    def transform(body):
        M = body.local if body.arm == -1 else workcell.data.oMi[body.joint_id] * body.local
        return coal.Transform3s(M.rotation, M.translation)

    result = coal.DistanceResult()
    coal.distance(
        body_a.shape, transform(body_a), body_b.shape, transform(body_b),
        coal.DistanceRequest(), result,
    )
    return result.min_distance


def close_arm_configurations(workcell, rng, count: int, low=0.01, high=0.2) -> list:
    """Random configurations whose arms come within `high` (non-hand pairs) while no arm pair
    is closer than `low` (smooth distances, clear of contact)."""
    import pinocchio as pin

    from solver.clearance import Clearance

    bare = Clearance(workcell, [])
    found = []
    while len(found) < count:
        q = random_positions(workcell, rng)
        pin.forwardKinematics(workcell.model, workcell.data, q)
        distances = [h.distance for h in bare.evaluate(within=high)[1]]
        if distances and min(distances) > low:
            found.append(q)
    return found
