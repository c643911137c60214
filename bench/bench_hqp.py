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
from solver.clearance import Clearance
from solver.convert import workcell_from_schema
from solver.limits import Constraints
from solver.plan import build_planner, plan, task_specs
from solver.planner import Planner
from solver.resolve import hqp
from solver.tasks import SECONDARY



def three_level_request() -> schemas.PlanRequest:
    body = json.loads(SQUARE.read_text())
    body.update(mode="hqp", solver="daqp", secondary={
        "absolute": [{"robot": 2, "type": "pointing", "axis": {"x": 1.0}, "world_axis": {"z": 1.0}}],
        "joint_limit_avoidance": True,
        "posture": True,
    })
    return schemas.PlanRequest.model_validate(body)


def request_planner(request: schemas.PlanRequest, wrap=None) -> Planner:
    """The planner solver.plan builds for `request` (no obstacles), its resolver optionally
    wrapped (a recorder)."""
    workcell = workcell_from_schema(request.workcell)
    planner = build_planner(request, workcell, Clearance(workcell, []), np.array(request.start))
    if wrap is not None:
        planner.resolver = wrap(planner.resolver)
    return planner


class Recorder:
    """A resolver that records what each step was asked (q, the last velocity, the primary
    tasks, the window) and lets the planner's own resolver answer."""

    def __init__(self, resolver):
        self.resolver, self.reports, self.steps = resolver, resolver.reports, []

    def seconds(self, window):
        return self.resolver.seconds(window)

    def __call__(self, state, tasks, limits, window):
        primary = [copy.copy(t) for t in tasks if t.level < SECONDARY]
        self.steps.append((state.q.copy(), state.velocity.copy(), primary, window))
        return self.resolver(state, tasks, limits, window)


def recorded_steps(request: schemas.PlanRequest) -> tuple[Planner, list]:
    """A real plan of `request`, and the inputs of each of its steps."""
    planner = request_planner(request, Recorder)
    planner.plan(np.array(request.start), task_specs(request))
    return planner, planner.resolver.steps


def hqp_step_replay(request: schemas.PlanRequest, shortcut: bool = True):
    """The planner's own steps of a real hqp plan of `request`, replayed: per step, what
    Pink's solve_ik + update does for its one QP (the kinematics, the tasks' rows, the hard
    bounds and the hierarchy's resolve). Returns (loop, steps, resolver)."""
    planner, steps = recorded_steps(request)
    resolver = planner.resolver.resolver
    resolver.qp.shortcut = shortcut
    planner.resolver = resolver

    def loop():
        for q, velocity, primary, window in steps:
            planner.step(planner.state(q, velocity), primary, window)

    return loop, len(steps), resolver


def recorded_problems(request: schemas.PlanRequest, count: int) -> list:
    """The hierarchies and hard constraints of a real hqp plan's first `count` steps."""
    planner, steps = recorded_steps(request)
    problems = []
    for q, velocity, primary, window in steps[:count]:
        state = planner.state(q, velocity)
        tasks = [*primary, *planner.tasks]
        hard = Constraints.of([limit.constraint(state, window.step) for limit in planner.limits])
        problems.append((hqp.Hierarchy.of_tasks(state, tasks), hard))
    return problems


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
    planner = request_planner(request)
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
    problems = recorded_problems(request, 100)
    levels = {len(h.names) - 1 for h, _ in problems}  # less the damping level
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
        qp = hqp.HierarchicalQP(backend, shortcut=False)
        times[f"tandem HQP resolve alone, {backend}, every level a QP (null-space form)"] = (
            best(lambda: [qp.solve(h, hard) for h, hard in problems], 2) / len(problems))
    times["tandem hqp whole integration step (reference, time scaling, diagnostics too)"] = planner_loop(request) / steps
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
