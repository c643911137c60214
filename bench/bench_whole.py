"""The whole square plan (POST /v1/plan's work: planning, timing, verification, metrics)
beside Pink + TOPP-RA doing the same job at the same path density, in one process: Pink
integrates the square's reference (RelativeFrameTask, solve_ik on daqp, dt 0.01 s, the
reference one step ahead), then the toppra package times the joint path under the same
velocity and acceleration limits on a grid of the same density as Tandem's (2 points per
path point, 200 to 2000). Also the timing's share of Tandem's plan. Needs pin-pink and
toppra (the bench and test extras). Run: make bench (or python bench/bench_whole.py)."""

from __future__ import annotations

import json

import numpy as np
import pink
import toppra
import toppra.algorithm as toppra_algorithm
import toppra.constraint as toppra_constraint
from pink.tasks import RelativeFrameTask

import schemas
import solver.deliver as deliver_module
from common import SQUARE, best, plan_share
from solver.clearance import Clearance
from solver.convert import workcell_from_schema
from solver.plan import build_planner, plan, task_specs

DT = 0.01


def reference_of(request: schemas.PlanRequest):
    """The square's reference (MoveReference) as Tandem's planner builds it, and its steps."""
    workcell = workcell_from_schema(request.workcell)
    q0 = np.array(request.start)
    outcome = build_planner(request, workcell, Clearance(workcell, []), q0).plan(
        q0, task_specs(request)
    )
    return outcome.segments[0].reference, len(outcome.path) - 1


def pink_and_toppra(request: schemas.PlanRequest, reference, steps: int) -> float:
    """Pink's closed loop along the reference, then TOPP-RA on the joint path it left."""
    workcell = workcell_from_schema(request.workcell)
    names = [f"{arm.name}/tool" for arm in workcell.arms]
    configuration = pink.Configuration(workcell.model, workcell.data, np.array(request.start))
    task = RelativeFrameTask(names[1], names[0], position_cost=1.0, orientation_cost=1.0)
    path = [configuration.q.copy()]
    for k in range(steps):
        task.set_target(reference.pose((k + 1) * DT))
        velocity = pink.solve_ik(configuration, [task], DT, solver="daqp", limits=[])
        configuration.integrate_inplace(velocity, DT)
        path.append(configuration.q.copy())
    points = np.array(path)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    keep = np.concatenate([[True], np.diff(arc) > 1e-9])
    s = arc[keep] / arc[keep][-1]
    spline = toppra.SplineInterpolator(s, points[keep])
    v, a = workcell.velocity_limit, workcell.acceleration_limit
    grid = int(np.clip(2 * len(s), 200, 2000))
    instance = toppra_algorithm.TOPPRA(
        [
            toppra_constraint.JointVelocityConstraint(np.column_stack([-v, v])),
            toppra_constraint.JointAccelerationConstraint(np.column_stack([-a, a])),
        ],
        spline,
        gridpoints=np.linspace(0.0, 1.0, grid),
        parametrizer="ParametrizeConstAccel",
    )
    trajectory = instance.compute_trajectory(0.0, 0.0)
    return float(trajectory.duration)


def timing_share(request: schemas.PlanRequest) -> tuple[float, float]:
    """(whole plan s, of which timing s): deliver's time_segment and sample, timed inside."""
    return plan_share(
        lambda: plan(request), [(deliver_module, "time_segment"), (deliver_module, "sample")]
    )


ROUNDS = 4  # rounds taken in turn, each row's best of 3 per round: drift hits every row alike


def main() -> None:
    body = json.loads(SQUARE.read_text())
    print(f"{'square (examples/square_two_ur5.json)':50s} {'ms':>8s} {'x pink+toppra':>14s}")
    reference, steps = reference_of(schemas.PlanRequest.model_validate(body))
    peer_request = schemas.PlanRequest.model_validate(body)
    runs = {f"pink ({steps} steps, daqp) + toppra": lambda: pink_and_toppra(peer_request, reference, steps)}
    requests = {}
    for mode in ("pinv", "hqp"):
        for label, secondary in (("the example", body["secondary"]), ("relative task only", {})):
            request = schemas.PlanRequest.model_validate(
                {**body, "mode": mode, "secondary": secondary}
            )
            requests[f"{mode}, {label}"] = request
            runs[f"tandem whole plan, {mode}, {label}"] = lambda request=request: plan(request)
    for run in runs.values():
        run()  # warm
    times = dict.fromkeys(runs, float("inf"))
    for _ in range(ROUNDS):
        for name, run in runs.items():
            times[name] = min(times[name], best(run, 3))
    peer = next(iter(times.values()))
    for name, seconds in times.items():
        print(f"{name:50s} {seconds * 1e3:8.1f} {seconds / peer:14.2f}")
    for name, request in requests.items():
        total, timed = timing_share(request)
        print(f"timing share of tandem's plan ({name}): {timed * 1e3:.1f} of {total * 1e3:.1f} ms "
              f"({timed / total:.0%})")


if __name__ == "__main__":
    main()
