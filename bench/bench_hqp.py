"""Cost of one HQP step (3 levels + damping, hard position / velocity / acceleration
bounds) beside Pink's one-level QP with the same limits (daqp and proxqp), in one process,
and the whole square plan in both modes. Run: make bench (or python bench/bench_hqp.py)."""

from __future__ import annotations

import copy
import json

import numpy as np
import pink
from pink.limits import AccelerationLimit, ConfigurationLimit, VelocityLimit
from pink.tasks import RelativeFrameTask

import schemas
from common import SQUARE, best
from solver.convert import workcell_from_schema
from solver.plan import plan
from solver.resolve import hqp




def three_level_request() -> schemas.PlanRequest:
    body = json.loads(SQUARE.read_text())
    body.update(mode="hqp", solver="daqp", secondary={
        "absolute": [{"robot": 2, "type": "pointing", "axis": {"x": 1.0}, "world_axis": {"z": 1.0}}],
        "joint_limit_avoidance": True,
        "posture": True,
    })
    return schemas.PlanRequest.model_validate(body)


def recorded_stacks(request: schemas.PlanRequest) -> list:
    """The per-step stacks of a real hqp plan of the square."""
    stacks = []
    original = hqp.HQPResolver.__call__

    def recording(self, stack):
        stacks.append(copy.deepcopy(stack))
        return original(self, stack)

    hqp.HQPResolver.__call__ = recording
    try:
        plan(request)
    finally:
        hqp.HQPResolver.__call__ = original
    return stacks


def hqp_step_cost(request: schemas.PlanRequest) -> tuple[float, int]:
    """Per step, what Pink's solve_ik + update does for its one QP, done for the HQP: the
    kinematics (J_R), the relative task's rates from a target pose and feed-forward, the
    secondary rows, the hard bounds and the hierarchy's resolve. Replayed over the steps of
    a real hqp plan of the square (configurations, previous joint velocities, targets)."""
    from solver.clearance import Clearance
    from solver.jacobians import KinematicState
    from solver.plan import HardLimits, PlannerSettings, _criteria, _task_spec
    from solver.planner import Planner
    from solver.sequence import pose_error
    from solver.stack import MatingTask, StepStack

    workcell = workcell_from_schema(request.workcell)
    q0 = np.array(request.start)
    settings = PlannerSettings(step=request.timing.sample_period, hard=HardLimits())
    resolver = hqp.HQPResolver(request.solver)
    planner = Planner(workcell, Clearance(workcell, []), _criteria(request, workcell, q0), resolver, settings)
    outcome = planner.plan(q0, [_task_spec(t) for t in request.tasks])
    h = settings.step
    gains = np.repeat([settings.position_gain, settings.orientation_gain], 3)
    steps = []
    for k in range(1, len(outcome.path) - 1):
        segment = outcome.segments[outcome.segment_of_point[k + 1]]
        if segment.reference is None:
            continue
        target, twist = segment.reference.at(outcome.tau[k])
        steps.append((outcome.path[k], (outcome.path[k] - outcome.path[k - 1]) / h, target, twist))

    def loop():
        for q, qdot, target, twist in steps:
            planner.qdot = qdot
            state = KinematicState(workcell, q)
            J_R = state.relative_jacobian()
            primary = MatingTask(J_R, twist + gains * pose_error(target, state.relative_pose))
            stack = StepStack(primary, planner.secondary_rows(state, [], []), planner.hard_constraints(state, h, [], []))
            resolver(stack)

    return best(loop) / len(steps), len(steps)


def planner_loop(request: schemas.PlanRequest) -> float:
    """The hqp planner's integration loop alone (no metrics, no timing), best of 3."""
    from solver.clearance import Clearance
    from solver.plan import HardLimits, PlannerSettings, _criteria, _task_spec
    from solver.planner import Planner

    workcell = workcell_from_schema(request.workcell)
    q0 = np.array(request.start)
    settings = PlannerSettings(step=request.timing.sample_period, hard=HardLimits())
    planner = Planner(workcell, Clearance(workcell, []), _criteria(request, workcell, q0), hqp.HQPResolver(request.solver), settings)
    tasks = [_task_spec(t) for t in request.tasks]
    return best(lambda: planner.plan(q0, tasks), 3)


def pink_step_cost(request: schemas.PlanRequest, steps: int, solver: str) -> float:
    """Per step: Pink's configuration update plus solve_ik on one RelativeFrameTask with
    configuration, velocity and acceleration limits: one QP."""
    workcell = workcell_from_schema(request.workcell)
    model = workcell.model
    model.lowerPositionLimit, model.upperPositionLimit = workcell.lower.copy(), workcell.upper.copy()
    model.velocityLimit = workcell.velocity_limit.copy()
    configuration = pink.Configuration(model, model.createData(), np.array(request.start))
    task = RelativeFrameTask("right/tool", "left/tool", position_cost=1.0, orientation_cost=1.0)
    task.set_target(configuration.get_transform("right/tool", "left/tool"))
    limits = [ConfigurationLimit(model), VelocityLimit(model), AccelerationLimit(model, workcell.acceleration_limit)]
    q = np.array(request.start)

    def loop():
        for _ in range(steps):
            configuration.update(q)
            pink.solve_ik(configuration, [task], 0.01, solver=solver, limits=limits)

    return best(loop) / steps


def floor(request: schemas.PlanRequest) -> list[tuple[str, float]]:
    """What any Python step of this design pays before building rows and bounds: the
    kinematics, two reference samples, two pose errors, and one bare daqp call."""
    import timeit

    import daqp
    import pinocchio as pin

    from solver.jacobians import KinematicState
    from solver.sequence import MoveReference, pose_error

    workcell = workcell_from_schema(request.workcell)
    q = np.array(request.start)
    state = KinematicState(workcell, q)
    T = state.relative_pose.copy()
    reference = MoveReference(T, [pin.SE3(T.rotation, T.translation + np.array([0.1, 0.0, 0.0]))], 0.1, 0.5, 0.01)
    J = np.ascontiguousarray(state.relative_jacobian())
    upper = np.concatenate([np.ones(12), np.zeros(6)])
    lower = np.concatenate([-np.ones(12), np.zeros(6)])
    sense = np.array([0] * 12 + [5] * 6, dtype=np.int32)

    def cost(function) -> float:
        return min(timeit.repeat(function, number=2000, repeat=3)) / 2000

    return [
        ("floor: kinematics + J_R", cost(lambda: KinematicState(workcell, q).relative_jacobian())),
        ("floor: two reference samples", cost(lambda: (reference.at(0.5), reference.at(0.51)))),
        ("floor: two pose errors", cost(lambda: (pose_error(T, T), pose_error(T, T)))),
        ("floor: one daqp QP (12 variables, 6 equalities, bounds)", cost(lambda: daqp.solve(np.eye(12), np.zeros(12), J, upper, lower, sense))),
    ]


def main() -> None:
    request = three_level_request()
    stacks = recorded_stacks(request)
    levels = {len(hqp.levels_from_stack(s).levels) for s in stacks}
    resolver = hqp.HQPResolver("daqp")
    forced = hqp.HQPResolver("daqp")
    forced.qp.shortcut = False
    rows = []
    for name, r in (("tandem HQP resolve, daqp (unconstrained hierarchy when it is feasible)", resolver),
                    ("tandem HQP resolve, daqp, every level a QP", forced)):
        rows.append((name, best(lambda: [r(s) for s in stacks]) / len(stacks)))
    for backend in ("proxqp", "osqp"):
        r = hqp.HQPResolver(backend)
        r.qp.shortcut = False
        rows.append((f"tandem HQP resolve, {backend}, every level a QP", best(lambda: [r(s) for s in stacks[:100]], 2) / 100))
    planner_steps = len(stacks)
    step, replayed = hqp_step_cost(request)
    rows.insert(0, (f"tandem HQP step: kinematics, task rows, hard bounds, resolve ({replayed} steps)", step))
    rows.append(("tandem hqp whole integration step (kinematics, stack, resolve)", planner_loop(request) / planner_steps))
    for solver in ("daqp", "proxqp"):
        rows.append((f"pink solve_ik + update, one QP, {solver}, same limits", pink_step_cost(request, 200, solver)))
    pink_daqp = rows[-2][1]
    rows += floor(request)
    print(f"square, 3 levels (relative; pointing; joint limits + posture) + damping, {planner_steps} steps; "
          f"levels per step: {sorted(levels)}")
    print(f"{'per step':72s} {'us':>8s} {'x pink daqp':>12s}")
    for name, seconds in rows:
        print(f"{name:72s} {seconds * 1e6:8.1f} {seconds / pink_daqp:12.2f}")
    body = json.loads(SQUARE.read_text())
    for mode in ("pinv", "hqp"):
        body["mode"] = mode
        square = schemas.PlanRequest.model_validate(body)
        print(f"whole square plan (examples/square_two_ur5.json), {mode}: {best(lambda: plan(square), 3) * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
