"""The collision model's cost: the fixture example (examples/fixture_two_ur5.json: obstacle
avoidance, arm clearance and joint-limit avoidance) planned in hqp mode on the URDF's meshes
(hulls in the planner, meshes in the verifier) and on link capsules: the planner's step,
beside Pink's daqp step on the same relative task and limits, and the verifier's share of
the whole plan; and the same on the meshes with self-clearance. Run: make bench (or python bench/bench_geometry.py)."""

from __future__ import annotations

import json

import numpy as np

import schemas
import solver.deliver as deliver_module
from bench_hqp import interleaved, pink_step_replay
from common import EXAMPLES, plan_share
from solver.convert import workcell_from_schema
from solver.plan import build_planner, plan, task_specs, workcell_clearance

FIXTURE = EXAMPLES / "fixture_two_ur5.json"


def request_with(collision: str, mode: str = "hqp", self_clearance=False) -> schemas.PlanRequest:
    body = json.loads(FIXTURE.read_text())
    body.update(mode=mode, solver="daqp")
    body["secondary"]["self_clearance"] = self_clearance
    for robot in body["workcell"]["robots"]:
        robot["collision"] = collision
    return schemas.PlanRequest.model_validate(body)


def planner_step(request: schemas.PlanRequest):
    """The planner's loop alone (no timing, no verification), and its step count."""
    workcell = workcell_from_schema(request.workcell)
    q0 = np.array(request.start)
    clearance = workcell_clearance(request, workcell, q0)
    planner = build_planner(request, workcell, clearance, q0)
    tasks = task_specs(request)
    steps = len(planner.plan(q0, tasks).path) - 1
    return (lambda: build_planner(request, workcell, clearance, q0).plan(q0, tasks)), steps


def verifier_share(request: schemas.PlanRequest) -> tuple[float, float]:
    """(whole plan s, of which the verifier s), best of 5."""
    return plan_share(lambda: plan(request), [(deliver_module.Verifier, "check")])


def main() -> None:
    meshes, capsules = request_with("auto"), request_with("capsules")
    selves = request_with("auto", self_clearance=0.02)
    mesh_loop, mesh_steps = planner_step(meshes)
    capsule_loop, capsule_steps = planner_step(capsules)
    self_loop, self_steps = planner_step(selves)
    pink_steps = 200
    times = interleaved({
        f"tandem hqp planner step, meshes (hulls), {mesh_steps} steps": (mesh_loop, mesh_steps),
        f"  + self-clearance 2 cm (self pairs on the meshes), {self_steps} steps": (
            self_loop, self_steps),
        f"tandem hqp planner step, link capsules, {capsule_steps} steps": (capsule_loop, capsule_steps),
        "pink solve_ik + update, one QP, daqp, same relative task and limits": (
            pink_step_replay(meshes, pink_steps, "daqp"), pink_steps),
    })
    pink = times["pink solve_ik + update, one QP, daqp, same relative task and limits"]
    capsule = times[f"tandem hqp planner step, link capsules, {capsule_steps} steps"]
    print(f"fixture example (examples/fixture_two_ur5.json), hqp / daqp: obstacle avoidance, arm clearance, "
          f"joint-limit avoidance")
    print(f"{'per step':72s} {'us':>8s} {'x pink daqp':>12s} {'x capsules':>11s}")
    for name, seconds in times.items():
        print(f"{name:72s} {seconds * 1e6:8.1f} {seconds / pink:12.2f} {seconds / capsule:11.2f}")
    for label, request in (("meshes", meshes), ("capsules", capsules), ("self", selves)):
        for mode in ("pinv", "hqp"):
            moded = schemas.PlanRequest.model_validate({**request.model_dump(), "mode": mode})
            plan(moded)  # warm
            total, verifier = verifier_share(moded)
            print(f"whole plan, {label}, {mode}: {total * 1e3:.1f} ms, of which the verifier "
                  f"{verifier * 1e3:.1f} ms ({verifier / total:.0%})")


if __name__ == "__main__":
    main()
