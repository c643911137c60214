"""Random but valid plan requests (fixed seed): every one ends as a trajectory, succeeded or
failed with a reason, never an exception."""

from __future__ import annotations

import copy

import numpy as np
import pytest

import schemas
from planning import example
from solver.errors import Deadline
from solver.plan import plan


def random_pose(rng, scale: float) -> dict:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    position = rng.normal(size=3) * scale + [0.0, 0.0, 0.2]
    return {"position": dict(zip("xyz", position.tolist())), "orientation": dict(zip("xyzw", q.tolist()))}


def random_request(rng) -> dict:
    body = copy.deepcopy(example("square_two_ur5"))
    body["start"] = (np.array(body["start"]) + rng.normal(size=12) * 0.3).tolist()
    tasks = []
    for _ in range(int(rng.integers(1, 3))):
        kind = rng.choice(["approach", "move", "screw"])
        if kind == "approach":
            tasks.append({"type": "approach", "target": random_pose(rng, 0.1)})
        elif kind == "move":
            tasks.append({"type": "move", "waypoints": [random_pose(rng, 0.05) for _ in range(int(rng.integers(1, 3)))]})
        else:
            tasks.append({"type": "screw", "axis": dict(zip("xyz", rng.normal(size=3).tolist())),
                          "pitch": float(rng.uniform(-0.01, 0.01)), "turns": float(rng.choice([-0.5, 0.3, 0.8]))})
    body["tasks"] = tasks
    body["mode"] = str(rng.choice(["pinv", "hqp"]))
    body["solver"] = str(rng.choice(["proxqp", "daqp"]))
    body["secondary"] = {"joint_limit_avoidance": bool(rng.random() < 0.5), "arm_clearance": [False, 0.02][int(rng.integers(2))]}
    return body


@pytest.mark.parametrize("seed", range(8))
def test_random_valid_requests_end_as_trajectories(seed):
    rng = np.random.default_rng(1000 + seed)
    body = random_request(rng)
    # A deadline far beyond these plans (~1-8 s here; 30 s was hit beside a CPU load): the
    # test is about how a plan ends, and a plan that never ends still meets it
    trajectory = plan(schemas.PlanRequest.model_validate(body), Deadline(600))
    assert trajectory.status in ("succeeded", "failed")
    assert trajectory.status == "succeeded" or trajectory.reason
    times = [p.time_from_start for p in trajectory.points]
    assert all(b > a for a, b in zip(times, times[1:]))
