"""The carry task's cost per step against the move task's on the same workcell: the
carry example (examples/carry_box_two_ur5.json: T_R held, the box along its world path,
joint-limit avoidance) and a move of T_R over the same distance from the same start, in
both modes (planner loop only, no timing or verification). Run: make bench (or python
bench/bench_carry.py)."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin

import schemas
from bench_hqp import interleaved
from common import EXAMPLES
from solver.convert import workcell_from_schema
from solver.jacobians import KinematicState
from solver.plan import build_planner, task_specs, workcell_clearance

CARRY = EXAMPLES / "carry_box_two_ur5.json"


def requests(mode: str) -> tuple[schemas.PlanRequest, schemas.PlanRequest]:
    """The carry example, and a move of T_R as long as the box's path (0.62 m), in `mode`."""
    body = json.loads(CARRY.read_text())
    body["mode"] = mode
    carry = schemas.PlanRequest.model_validate(body)
    workcell = workcell_from_schema(carry.workcell)
    T_R = KinematicState(workcell, np.array(carry.start)).relative_pose
    q = [float(c) for c in pin.Quaternion(T_R.rotation).coeffs()]  # x, y, z, w
    pose = lambda dx, dy: {  # noqa: E731
        "position": dict(zip("xyz", (T_R.translation + [dx, dy, 0.0]).tolist())),
        "orientation": dict(zip("xyzw", q)),
    }
    body["tasks"] = [{"type": "move", "waypoints": [pose(0.16, 0.0), pose(0.16, 0.3), pose(0.0, 0.3)]}]
    return carry, schemas.PlanRequest.model_validate(body)


def planner_loop(request: schemas.PlanRequest):
    workcell = workcell_from_schema(request.workcell)
    q0 = np.array(request.start)
    clearance = workcell_clearance(request, workcell, q0)
    tasks = task_specs(request)
    outcome = build_planner(request, workcell, clearance, q0).plan(q0, tasks)
    assert outcome.failure is None, outcome.failure
    steps = len(outcome.path) - 1
    return (lambda: build_planner(request, workcell, clearance, q0).plan(q0, tasks)), steps


def main() -> None:
    loops = {}
    for mode in ("pinv", "hqp"):
        carry, move = requests(mode)
        for name, request in (("carry", carry), ("move", move)):
            loop, steps = planner_loop(request)
            loops[f"{mode} {name}, {steps} steps"] = (loop, steps)
    times = interleaved(loops)
    print("carry example (examples/carry_box_two_ur5.json) against a move of T_R as long")
    print(f"{'per step':40s} {'us':>8s} {'x move':>8s}")
    for name, seconds in times.items():
        mode = name.split()[0]
        move = next(v for k, v in times.items() if k.startswith(f"{mode} move"))
        print(f"{name:40s} {seconds * 1e6:8.1f} {seconds / move:8.2f}")


if __name__ == "__main__":
    main()
