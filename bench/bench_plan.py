"""Plan time for the square request, and the cost of one integration step beside the same
closed loop in Pink (pin-pink's RelativeFrameTask, QP-based differential IK), in one process.

Run: make bench (or python bench/bench_plan.py)."""

from __future__ import annotations

import copy
import json

import numpy as np
import pink
from pink.tasks import RelativeFrameTask

import schemas
from common import SQUARE, best
from solver.clearance import Clearance
from solver.convert import workcell_from_schema
from solver.plan import build_planner, plan, task_specs
from solver.sequence import error_norms

REPEAT = 5



def tandem_loop(request: schemas.PlanRequest):
    """The planner's integration loop alone (no metrics, no timing), as solver.plan builds it."""
    workcell = workcell_from_schema(request.workcell)
    q0 = np.array(request.start)
    planner = build_planner(request, workcell, Clearance(workcell, []), q0)
    return workcell, planner.plan(q0, task_specs(request))


def pink_loop(request: schemas.PlanRequest, reference, steps: int, solver: str):
    """The same square through Pink: each step, the relative frame task's target is the
    reference pose one step ahead; solve_ik's QP gives v; integrate."""
    workcell = workcell_from_schema(request.workcell)
    names = [f"{arm.name}/tool" for arm in workcell.arms]
    configuration = pink.Configuration(workcell.model, workcell.data, np.array(request.start))
    task = RelativeFrameTask(names[1], names[0], position_cost=1.0, orientation_cost=1.0)
    dt = 0.01
    worst = 0.0
    for k in range(steps):
        target, _ = reference.at((k + 1) * dt)
        task.set_target(target)
        velocity = pink.solve_ik(configuration, [task], dt, solver=solver, limits=[])
        configuration.integrate_inplace(velocity, dt)
        current = configuration.get_transform(names[1], names[0])
        worst = max(worst, error_norms(target, current)[0])
    return worst


def main() -> None:
    body = json.loads(SQUARE.read_text())
    request = schemas.PlanRequest.model_validate(body)
    bare = schemas.PlanRequest.model_validate({**copy.deepcopy(body), "secondary": {}})

    full_plan = best(lambda: plan(request))
    loop_secondary = best(lambda: tandem_loop(request))
    loop_bare = best(lambda: tandem_loop(bare))
    _, outcome = tandem_loop(bare)
    steps = len(outcome.path) - 1
    reference = outcome.segments[0].reference
    rows = [("tandem pinv, relative task only", loop_bare / steps),
            ("tandem pinv, + joint limits + arm clearance (the example)", loop_secondary / steps)]
    accuracy = {}
    for solver in ("daqp", "proxqp"):
        seconds = best(lambda: pink_loop(bare, reference, steps, solver))
        accuracy[solver] = pink_loop(bare, reference, steps, solver)
        rows.append((f"pink RelativeFrameTask, solve_ik {solver}", seconds / steps))
    baseline = rows[0][1]
    print(f"square request (examples/square_two_ur5.json): {steps} integration steps")
    print(f"  full POST /v1/plan work (plan + metrics + timing): {full_plan * 1e3:.1f} ms, best of {REPEAT}")
    print(f"{'per integration step':60s} {'us/step':>9s} {'x tandem':>9s}")
    for name, seconds in rows:
        print(f"{name:60s} {seconds * 1e6:9.1f} {seconds / baseline:9.2f}")
    print("tracking error of the square, max over steps: "
          + ", ".join(f"pink/{s} {e * 1e3:.3f} mm" for s, e in accuracy.items()))


if __name__ == "__main__":
    main()
