"""Held parts (tool.geometry): their shapes take part in obstacle and arm clearance, the two
parts may meet, and bad shapes are refused naming the field."""

from __future__ import annotations

import base64
import struct

import numpy as np
import pinocchio as pin
import pytest

import schemas
from planning import example, positions, run
from solver.convert import workcell_from_schema
from solver.errors import InvalidInput


def _stl(triangles) -> bytes:
    """A binary STL of the given triangles (three xyz points each)."""
    data = b"\0" * 80 + struct.pack("<I", len(triangles))
    for triangle in triangles:
        data += struct.pack("<3f", 0, 0, 0) + b"".join(struct.pack("<3f", *p) for p in triangle) + b"\0\0"
    return data


FLAT_STL = _stl([((0, 0, 0), (0.1, 0, 0), (0, 0.1, 0)), ((0.1, 0, 0), (0.1, 0.1, 0), (0, 0.1, 0))])


def _part_tip(body: dict, offset: float, q: np.ndarray) -> np.ndarray:
    """The world position of a point `offset` along the left tool's z, at q (forward
    kinematics of the workcell's tool frame)."""
    workcell = workcell_from_schema(schemas.Workcell.model_validate(body["workcell"]))
    pin.forwardKinematics(workcell.model, workcell.data, q)
    pin.updateFramePlacements(workcell.model, workcell.data)
    return workcell.data.oMf[workcell.tool_frame_ids[0]].act(np.array([0.0, 0.0, offset]))


def test_a_held_sphere_is_measured_against_an_obstacle_as_two_spheres_are():
    # The left tool holds a 1 cm ball 12 cm along its z (past the gripper capsule); a 2 cm
    # sphere sits 5 cm beside the ball at the start. The reported obstacle distance is the
    # two spheres' closed-form distance, least over the returned samples.
    body = example("square_two_ur5")
    body["secondary"] = {}
    body["workcell"]["robots"][0]["tool"]["geometry"] = [{"type": "sphere", "center": {"z": 0.12}, "radius": 0.01}]
    ball = _part_tip(body, 0.12, np.array(body["start"]))
    center = ball + np.array([0.0, 0.05, 0.0])
    body["workcell"]["obstacles"] = [{"type": "sphere", "center": dict(zip("xyz", center.tolist())), "radius": 0.02}]
    trajectory = run(body)
    assert trajectory.status == "succeeded"
    closed_form = [np.linalg.norm(_part_tip(body, 0.12, q) - center) - 0.03 for q in positions(trajectory)]
    assert trajectory.metrics.min_obstacle_distance == pytest.approx(min(closed_form), abs=1e-6)
    # Without the part, the gripper capsule alone is far farther.
    del body["workcell"]["robots"][0]["tool"]["geometry"]
    assert run(body).metrics.min_obstacle_distance > min(closed_form) + 0.02


def test_the_bolt_and_nut_meet_by_design_and_the_screw_succeeds():
    body = example("nut_bolt_parts")
    for mode in ("pinv", "hqp"):
        trajectory = run({**body, "mode": mode})
        assert trajectory.status == "succeeded", trajectory.reason


@pytest.mark.parametrize(
    ("part", "loc", "words"),
    [
        ({"type": "mesh", "data": base64.b64encode(b"not a mesh").decode()}, ["tool", "geometry", 0, "data"], "could not be read"),
        ({"type": "mesh", "data": "%%%"}, ["tool", "geometry", 0, "data"], "base64"),
        ({"type": "sphere", "radius": -1.0}, ["tool", "geometry", 0, "sphere", "radius"], ""),
        # A plate: qhull, which builds the hull, cannot take it (and once brought a worker down).
        ({"type": "mesh", "data": base64.b64encode(FLAT_STL).decode()}, ["tool", "geometry", 0, "data"], "plane"),
    ],
)
def test_bad_part_shapes_are_refused_naming_the_field(part, loc, words):
    body = example("square_two_ur5")
    body["workcell"]["robots"][0]["tool"]["geometry"] = [part]
    try:
        run(body)
    except InvalidInput as error:  # past the schema: the model cannot be built
        assert list(error.loc)[-len(loc):] == loc and words in error.msg
        return
    except Exception as error:  # the schema's own refusal (pydantic)
        assert any(list(e["loc"])[-len(loc):] == loc for e in error.errors()), error.errors()
        return
    raise AssertionError("accepted")
