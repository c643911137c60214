"""Cost of one HQP step (3 levels + damping, hard position / velocity / acceleration
bounds) beside Pink's one-level QP with the same limits (daqp and proxqp), in one process,
and the whole square plan in both modes. Run: make bench (or python bench/bench_hqp.py)."""

from __future__ import annotations

import copy
import json
import math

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


def hqp_planner(request: schemas.PlanRequest, resolver: hqp.HQPResolver):
    """The planner solver.plan builds for an hqp request (no obstacles), with `resolver`."""
    from solver.clearance import Clearance
    from solver.plan import HardLimits, PlannerSettings, secondary_criteria
    from solver.planner import Planner

    workcell = workcell_from_schema(request.workcell)
    settings = PlannerSettings(step=request.timing.sample_period, hard=HardLimits())
    return Planner(workcell, Clearance(workcell, []), secondary_criteria(request, workcell, np.array(request.start)), resolver, settings)


def hqp_step_replay(request: schemas.PlanRequest, shortcut: bool = True):
    """A loop over the steps of a real hqp plan of `request` (configurations, previous
    joint velocities, reference targets) doing, per step, what Pink's solve_ik + update does
    for its one QP: the kinematics (J_R), the relative task's rates from the target pose
    and feed-forward, the secondary rows, the hard bounds and the hierarchy's resolve.
    Returns (loop, steps, resolver)."""
    from solver.jacobians import KinematicState
    from solver.plan import task_specs
    from solver.sequence import pose_error
    from solver.stack import MatingTask, StepStack

    resolver = hqp.HQPResolver(request.solver)
    resolver.qp.shortcut = shortcut
    planner = hqp_planner(request, resolver)
    workcell, settings = planner.workcell, planner.settings
    outcome = planner.plan(np.array(request.start), task_specs(request))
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

    return loop, len(steps), resolver


def pink_step_replay(request: schemas.PlanRequest, steps: int, solver: str):
    """Pink's configuration update plus solve_ik on one RelativeFrameTask with
    configuration, velocity and acceleration limits (one QP), `steps` times."""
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

    return loop


def planner_loop(request: schemas.PlanRequest) -> float:
    """The hqp planner's integration loop alone (no metrics, no timing), best of 3."""
    from solver.plan import task_specs

    planner = hqp_planner(request, hqp.HQPResolver(request.solver))
    q0 = np.array(request.start)
    tasks = task_specs(request)
    return best(lambda: planner.plan(q0, tasks), 3)


def limit_hitting_screw() -> schemas.PlanRequest:
    """The nut-on-bolt screw with the right wrist started at +pi/2, where pinv crosses the
    wrist's limit and hqp holds it there (tests/test_hqp.py), with the square's 3 levels."""
    body = json.loads((SQUARE.parent / "screw_nut_bolt.json").read_text())
    body["start"][11] = math.pi / 2
    body.update(mode="hqp", solver="daqp", secondary=three_level_request().secondary.model_dump())
    return schemas.PlanRequest.model_validate(body)


def interleaved(loops: dict[str, tuple], rounds: int = 3) -> dict[str, float]:
    """Per-step seconds of each (loop, steps), best over `rounds` rounds taken in turn (the
    machine's drift hits every row alike)."""
    times = {name: math.inf for name in loops}
    for _ in range(rounds):
        for name, (loop, steps) in loops.items():
            times[name] = min(times[name], best(loop, 3) / steps)
    return times


def daqp_native_mode(problems: int = 5, seed: int = 3) -> tuple[float, float]:
    """DAQP's own hierarchical mode (break_points) on random 3-level problems (6, 4 and 5 rows
    on 12 unknowns, so level 3 is overdetermined): how much worse its level-3 residual is
    than the lexicographic optimum (Siciliano & Slotine's null-space recursion), with the
    rows as drawn and with every row scaled to unit length. Returns the two worst gaps."""
    import daqp

    rng = np.random.default_rng(seed)
    n = 12

    def null_space_hierarchy(levels):
        x, P = np.zeros(n), np.eye(n)
        for A, b in levels:
            M = A @ P
            M_pinv = np.linalg.pinv(M, rcond=1e-10)
            x = x + M_pinv @ (b - A @ x)
            P = P - M_pinv @ M
        return x

    def native(levels):
        A = np.vstack([A for A, _ in levels])
        b = np.concatenate([b for _, b in levels])
        upper, lower = np.concatenate([np.full(n, 100.0), b]), np.concatenate([np.full(n, -100.0), b])
        breaks = np.cumsum([n] + [A.shape[0] for A, _ in levels]).astype(np.int32)
        x, _, _, _ = daqp.solve(np.eye(n), np.zeros(n), A, upper, lower, np.zeros(upper.size, dtype=np.int32),
                                break_points=breaks)
        return np.asarray(x)

    gaps = {False: 0.0, True: 0.0}
    for _ in range(problems):
        drawn = [(rng.normal(size=(m, n)), rng.normal(size=m)) for m in (6, 4, 5)]
        for unit in (False, True):
            levels = drawn
            if unit:
                levels = [(A / np.linalg.norm(A, axis=1)[:, None], b / np.linalg.norm(A, axis=1)) for A, b in drawn]
            A3, b3 = levels[2]
            best_x = null_space_hierarchy(levels)
            gaps[unit] = max(gaps[unit], np.linalg.norm(A3 @ native(levels) - b3) - np.linalg.norm(A3 @ best_x - b3))
    return gaps[False], gaps[True]


def main() -> None:
    request = three_level_request()
    stacks = recorded_stacks(request)
    levels = {len(hqp.levels_from_stack(s).levels) for s in stacks}
    step, steps, resolver = hqp_step_replay(request)
    forced_step, _, forced = hqp_step_replay(request, shortcut=False)
    pink_steps = 200
    loops = {
        f"tandem HQP step ({steps} steps), daqp: closed form, QPs where a bound binds": (step, steps),
        "tandem HQP step, daqp, every level a QP": (forced_step, steps),
        "pink solve_ik + update, one QP, daqp, same limits": (pink_step_replay(request, pink_steps, "daqp"), pink_steps),
        "pink solve_ik + update, one QP, proxqp, same limits": (pink_step_replay(request, pink_steps, "proxqp"), pink_steps),
    }
    times = interleaved(loops)
    resolver.qp.counts.clear()
    step()
    closed_form_share = resolver.qp.counts["closed form"] / max(sum(resolver.qp.counts.values()), 1)
    for backend in ("proxqp", "osqp"):
        r = hqp.HQPResolver(backend)
        r.qp.shortcut = False
        times[f"tandem HQP resolve alone, {backend}, every level a QP (null-space form)"] = (
            best(lambda: [r(s) for s in stacks[:100]], 2) / 100)
    times["tandem hqp whole integration step (reference, time scaling, diagnostics too)"] = planner_loop(request) / len(stacks)
    screw_step, screw_steps, screw_resolver = hqp_step_replay(limit_hitting_screw())
    screw_row = f"tandem HQP step, daqp, limit-hitting screw, same 3 levels ({screw_steps} steps)"
    times.update(interleaved({screw_row: (screw_step, screw_steps),
                              "pink solve_ik + update, one QP, daqp, same limits": loops["pink solve_ik + update, one QP, daqp, same limits"]}))
    screw_resolver.qp.counts.clear()
    screw_step()
    screw_share = screw_resolver.qp.counts["QPs"] / max(sum(screw_resolver.qp.counts.values()), 1)

    pink_daqp = times["pink solve_ik + update, one QP, daqp, same limits"]
    print(f"square, 3 levels (relative; pointing; joint limits + posture) + damping, hard position / velocity / "
          f"acceleration bounds; levels per step: {sorted(levels)}; closed form on {closed_form_share:.0%} of steps")
    print(f"limit-hitting screw: a bound binds (the QPs decide) on {screw_share:.0%} of steps")
    print(f"{'per step':80s} {'us':>8s} {'x pink daqp':>12s}")
    for name, seconds in times.items():
        print(f"{name:80s} {seconds * 1e6:8.1f} {seconds / pink_daqp:12.2f}")
    drawn, unit = daqp_native_mode()
    print(f"daqp native hierarchical mode, level 3 residual above the lexicographic optimum (worst of 5): "
          f"{drawn:.3g} (rows as drawn), {unit:.2g} (unit rows)")
    body = json.loads(SQUARE.read_text())
    for mode in ("pinv", "hqp"):
        body["mode"] = mode
        square = schemas.PlanRequest.model_validate(body)
        print(f"whole square plan (examples/square_two_ur5.json), {mode}: {best(lambda: plan(square), 3) * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
