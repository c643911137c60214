"""A reference that cannot be tracked at its speed is planned again slower, not lost: the
square's keep-speed moves at the schema's speed caps (5 m/s, 10 rad/s) succeed in both
modes, say so in warnings, and their samples keep the joints' velocity limits (read here
from the samples by finite differences, and the limits from pinocchio's model of the
original URDF)."""

from __future__ import annotations

import copy

import numpy as np
import pinocchio as pin
import pytest
from conftest import UR5_URDF, example_robot_data_dir
from in_process import ready_client
from planning import example

from service.app import create_app
from service.settings import Settings


@pytest.mark.parametrize("mode", ["hqp", "pinv"])
def test_keep_speed_moves_at_the_speed_caps_are_slowed_not_lost(mode):
    body = copy.deepcopy(example("square_two_ur5"))
    body["mode"] = mode
    for task in body["tasks"]:
        if task["type"] == "move":
            task.update(linear_speed=5.0, angular_speed=10.0, keep_speed=True)
    # a deadline out of the way: four attempts' time, twice as long beside a CPU load, is not
    # what is tested
    with ready_client(create_app(Settings(deadline=600.0))) as client:
        answer = client.post("/v1/plan", json=body).json()
    assert answer["status"] == "succeeded", answer["reason"]
    assert any("of its speed" in w for w in answer["warnings"]), answer["warnings"]
    model = pin.buildModelFromUrdf(str(example_robot_data_dir() / UR5_URDF))
    limit = np.tile(model.velocityLimit, 2)
    t = np.array([p["time_from_start"] for p in answer["points"]])
    Q = np.array([p["positions"] for p in answer["points"]])
    rates = np.abs(np.diff(Q, axis=0)) / np.diff(t)[:, None]
    assert np.all(rates <= limit * 1.001), (rates.max(axis=0), limit)
