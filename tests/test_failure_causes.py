"""Failures that name their true cause (API.md v1.2), each against a live server on a cell
whose cause is built in, and checked with an independent model: bench/cells.py's pinocchio
and coal on the arms' original example-robot-data URDFs and meshes.

Every failure's times are the returned trajectory's: `failure.time` is its last sample's
time, and the detail quotes no other clock."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import coal
import httpx
import numpy as np
import pytest

from live import LiveServer

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "bench"))
import cells  # noqa: E402

ARMS = ("left", "right")


# s: these plans' time is not what is tested (a stretched hqp approach takes 14 s here, twice
# that beside a CPU load); the deadline stays out of the way on a machine twice as slow
DEADLINE = "600"


@pytest.fixture(scope="module")
def server():
    with LiveServer(TANDEM_DEADLINE=DEADLINE) as live:
        yield live


def _plan(server, cell: cells.Cell, mode: str) -> dict:
    response = httpx.post(server.url + "/v1/plan", json={**cell.request, "mode": mode}, timeout=float(DEADLINE) + 60)
    assert response.status_code == 200, response.text
    answer = response.json()
    failure = answer["failure"]
    if failure is not None:  # one clock: the returned trajectory's
        assert failure["time"] == answer["points"][-1]["time_from_start"]
        assert not re.search(r"\bt = ", failure["detail"]), failure["detail"]
    return answer


def _first(make, *args):
    for seed in range(6):
        cell = make(*args, seed)
        if cell is not None:
            return cell
    raise AssertionError(f"no cell for {args}")


def _pair(cell: cells.Cell) -> cells.Pair:
    base = cell.request["workcell"]["robots"][1]["base"]["position"]
    return cells.Pair(*cell.pair, base["x"], base["y"])


def _sphere(obstacle: dict):
    c = obstacle["center"]
    return coal.Sphere(obstacle["radius"]), coal.Transform3s(np.eye(3), np.array([c["x"], c["y"], c["z"]]))


@pytest.mark.parametrize("mode", ["hqp", "pinv"])
def test_a_start_in_collision_fails_before_any_task_naming_the_pair(server, mode):
    cell = _first(cells.infeasible_cell, "ur5", "ur5", "start_collision")
    pair, q0 = _pair(cell), np.array(cell.request["start"])
    shape, pose = _sphere(cell.request["workcell"]["obstacles"][0])
    colliding = [f"{ARMS[arm]}/{name}" for (arm, name), d in pair.obstacle_distances(q0, shape, pose, exact=True) if d < 0]
    assert colliding, "the cell's start must collide on the meshes themselves"
    answer = _plan(server, cell, mode)
    failure = answer["failure"]
    assert failure["kind"] == "start_collision" and failure["task"] is None, failure
    assert len(answer["points"]) == 1 and failure["time"] == 0.0
    assert any(name in failure["detail"] for name in colliding), (failure["detail"], colliding)
    assert "obstacle 0" in failure["detail"]


def _reach_bound(arm: cells.ArmModel) -> float:
    """How far the tool can be from the base: the joints' offsets and the tool, by pinocchio's
    model of the original URDF (the chain's frames, triangle inequality)."""
    model = arm.model
    return sum(float(np.linalg.norm(model.jointPlacements[j].translation)) for j in range(1, model.njoints)) + float(
        np.linalg.norm(model.frames[arm.tool_frame].placement.translation)
    )


@pytest.mark.parametrize("mode", ["hqp", "pinv"])
def test_a_target_beyond_the_arms_reach_fails_at_once_as_unreachable_for_reach(server, mode):
    cell = _first(cells.infeasible_cell, "panda", "ur5", "reach")
    pair = _pair(cell)
    bound = float(np.linalg.norm(pair.bases[1].translation)) + sum(_reach_bound(a) for a in pair.arms)
    assert bound < 4.0  # the target's 4 m is beyond any configuration
    answer = _plan(server, cell, mode)
    failure = answer["failure"]
    assert (failure["kind"], failure["cause"], failure["task"]) == ("unreachable", "reach", 0), failure
    assert len(answer["points"]) == 1


def test_a_recovery_blocked_by_an_obstacle_fails_as_start_limits_and_never_collides(server):
    cell = _first(cells.infeasible_cell, "panda", "panda", "start_limits")
    pair, q0 = _pair(cell), np.array(cell.request["start"])
    shape, pose = _sphere(cell.request["workcell"]["obstacles"][0])
    on_limit = q0.copy()
    on_limit[0] = pair.upper[0]
    assert pair.obstacle_distance(on_limit, shape, pose, exact=True) < 0  # the way back collides
    answer = _plan(server, cell, "hqp")
    failure = answer["failure"]
    assert (failure["kind"], failure["task"]) == ("start_limits", -1), failure
    assert "left/panda_joint1" in failure["detail"] and "collide" in failure["detail"]
    for point in answer["points"]:
        assert pair.obstacle_distance(np.array(point["positions"]), shape, pose, exact=True) > 0


def test_a_wall_between_the_parts_is_unreachable_for_clearance_naming_the_pairs(server):
    cell = _first(cells.infeasible_cell, "ur5", "ur5", "obstacle")
    answer = _plan(server, cell, "hqp")
    failure = answer["failure"]
    assert (failure["kind"], failure["cause"]) == ("unreachable", "clearance"), failure
    named = re.findall(r"(left|right)/(\w+) – obstacle 0", failure["detail"])
    assert named, failure["detail"]
    # the pairs named hold there: by the independent model, within 2 cm of the 5 mm kept
    wall = cell.request["workcell"]["obstacles"][0]
    centre = np.array([wall["pose"]["position"][k] for k in "xyz"])
    size = [wall["size"][k] for k in "xyz"]
    distances = dict(_pair(cell).obstacle_distances(
        np.array(answer["points"][-1]["positions"]), coal.Box(*size), coal.Transform3s(np.eye(3), centre)))
    for arm, link in named:
        assert distances[(ARMS.index(arm), link)] < 0.005 + 0.02, (arm, link, distances)
    # the active constraints are named by their bodies, never by indices
    active = [c["name"] for s in answer["segments"] for c in (s["diagnostics"] or {}).get("active_constraints", [])]
    assert any(" – obstacle 0" in name for name in active), active
    assert not any(re.search(r"\b(arms|self|link) \d", name) for name in active), active


def test_a_stretched_pair_is_unreachable_as_singular(server):
    """A target 10 % beyond the tools' farthest apart (found here by maximising the distance on
    the independent model) but within the service's loose bound: the planner tries, the arms
    stretch towards it and J_R loses rank."""
    cell = _first(cells.infeasible_cell, "ur5", "ur5", "reach")
    pair = _pair(cell)
    q = np.array(cell.request["start"])
    for _ in range(300):  # gradient ascent of |p_R|^2 on the independent model
        T_R, J = pair.relative_jacobian(q)
        q = np.clip(q + 0.2 * (T_R.translation @ (T_R.rotation @ J[:3])), pair.lower, pair.upper)
    farthest = float(np.linalg.norm(pair.relative(q).translation))
    target = cell.request["tasks"][0]["target"]
    target["position"] = {"x": 0.0, "y": 0.0, "z": 1.1 * farthest}
    answer = _plan(server, cell, "hqp")
    failure = answer["failure"]
    assert (failure["kind"], failure["cause"]) == ("unreachable", "singular"), failure
