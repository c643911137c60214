"""What a controller reads from the returned trajectories: the quintic through each sample
interval's positions, velocities and accelerations (joint_trajectory_controller), at 1 kHz,
built here by scipy (BPoly.from_derivatives, independent of solver/quintic.py) and held to
the request's limits. For the examples in both modes (and, with --cells N, the cells
benchmark's feasible cells), it prints the worst velocity, acceleration and jerk ratios; the
cost of jerk limits (the jerk-limited duration over the acceleration-limited TOPP-RA optimum
of the same paths, every task time-optimal); the timing's share of the plan's compute; and
each move leg's mean relative speed against its linear_speed.

Run: python bench/bench_controller.py [--cells N --seed S | --load cells.json] (in
`make bench`).
"""

from __future__ import annotations

import argparse
import copy
import json
from pathlib import Path

import numpy as np
import pinocchio as pin
from scipy.interpolate import BPoly

import schemas
import solver.deliver as deliver_module
import solver.timing as timing_module
from common import EXAMPLES, plan_share
from solver.convert import workcell_from_schema
from solver.plan import plan

NAMES = (
    "square_two_ur5",
    "screw_nut_bolt",
    "reversal_then_mate",
    "approach_screw_two_panda",
    "carry_box_two_ur5",
    "fixture_two_ur5",
    "folded_arm_two_ur5",
)
FRANKA_JERK = 7500.0  # rad/s^3, Franka's published joint jerk limit


def effective_limits(body: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The request's velocity, acceleration and jerk limits (scales and overrides applied)."""
    workcell = workcell_from_schema(schemas.Workcell.model_validate(body["workcell"]))
    timing = body.get("timing", {})
    velocity = workcell.velocity_limit * timing.get("velocity_scale", 1.0)
    acceleration = workcell.acceleration_limit * timing.get("acceleration_scale", 1.0)
    jerk = getattr(workcell, "jerk_limit", np.full(workcell.dof, np.inf)).copy()
    given = timing.get("jerk_limits")
    if given is not None:
        jerk[:] = given
    for override in timing.get("limits", []):
        k = workcell.joint_names.index(override["joint"])
        velocity[k] = override.get("velocity") or velocity[k]
        acceleration[k] = override.get("acceleration") or acceleration[k]
        jerk[k] = override.get("jerk") or jerk[k]
    return velocity, acceleration, jerk


def controller_reading(trajectory, rate: float = 1000.0):
    """(t, qd, qdd, qddd) of the quintic through the samples at `rate` Hz, by scipy."""
    t = np.array([p.time_from_start for p in trajectory.points])
    q = np.array([p.positions for p in trajectory.points])
    v = np.array([p.velocities for p in trajectory.points])
    a = np.array([p.accelerations for p in trajectory.points])
    if len(t) < 2:
        zero = np.zeros((1, q.shape[1]))
        return t, zero, zero, zero
    probe = np.arange(0.0, t[-1], 1.0 / rate)
    columns = []
    for j in range(q.shape[1]):
        poly = BPoly.from_derivatives(t, np.stack([q[:, j], v[:, j], a[:, j]], axis=1))
        columns.append([poly.derivative(k)(probe) for k in (1, 2, 3)])
    qd, qdd, qddd = (np.array([c[k] for c in columns]).T for k in range(3))
    return probe, qd, qdd, qddd


def worst_ratios(body: dict, trajectory) -> tuple[float, float, float]:
    velocity, acceleration, jerk = effective_limits(body)
    _, qd, qdd, qddd = controller_reading(trajectory)
    with np.errstate(invalid="ignore"):
        jerk_ratio = np.where(np.isfinite(jerk), np.abs(qddd) / jerk, 0.0)
    return (
        float((np.abs(qd) / velocity).max()),
        float((np.abs(qdd) / acceleration).max()),
        float(jerk_ratio.max()),
    )


class OptimumRecorder:
    """Records, for every leg the timing verifies, TOPP-RA's duration under the full limits
    (the acceleration-limited optimum of that path) beside the duration delivered."""

    def __init__(self):
        self.optimum = 0.0
        self.delivered = 0.0
        self.original = timing_module._verified_timing

    def __enter__(self):
        def recorded(arc, point_count, limits, period, deadline):
            law = timing_module._topp_law(
                arc, limits.velocity, limits.acceleration, 2000, timing_module.NO_DEADLINE
            )
            piece = self.original(arc, point_count, limits, period, deadline)
            if law is not None and piece is not None:
                self.optimum += law.duration
                self.delivered += piece.duration
            return piece

        timing_module._verified_timing = recorded
        return self

    def __exit__(self, *exc):
        timing_module._verified_timing = self.original


def time_optimal(body: dict, jerk: float | None) -> dict:
    body = copy.deepcopy(body)
    for task in body["tasks"]:
        if task["type"] != "approach":
            task["keep_speed"] = False
    body.setdefault("timing", {})
    if jerk is not None:
        body["timing"]["jerk_limits"] = jerk
    return body


def jerk_cost(body: dict) -> tuple[float, float] | None:
    """(delivered / optimum without jerk limits, with Franka's jerk limit on every joint)."""
    if not hasattr(timing_module, "_topp_law"):
        return None  # a timing without the smoothing pass
    ratios = []
    for jerk in (None, FRANKA_JERK):
        with OptimumRecorder() as recorder:
            plan(schemas.PlanRequest.model_validate(time_optimal(body, jerk)))
        ratios.append(recorder.delivered / max(recorder.optimum, 1e-12))
    return ratios[0], ratios[1]


def timing_share(request) -> float:
    """The share of one plan's wall time spent timing and sampling (common.plan_share)."""
    whole, timing = plan_share(
        lambda: plan(request), [(deliver_module, "time_segment"), (deliver_module, "sample")], 1
    )
    return timing / whole


def leg_speeds(body: dict, trajectory) -> list[float]:
    """Each move leg's mean relative speed over its linear_speed (legs end at rest)."""
    workcell = workcell_from_schema(schemas.Workcell.model_validate(body["workcell"]))
    t = np.array([p.time_from_start for p in trajectory.points])
    q = np.array([p.positions for p in trajectory.points])
    v = np.array([p.velocities for p in trajectory.points])
    out = []
    for segment in trajectory.segments:
        task = body["tasks"][segment.task] if segment.task >= 0 else None
        if not task or task["type"] != "move" or not task.get("keep_speed", True):
            continue
        span = range(segment.start_index, segment.end_index + 1)
        at_rest = [k for k in span if not np.any(v[k])]
        for a, b in zip(at_rest[:-1], at_rest[1:]):
            if b - a < 2:
                continue
            poses = []
            for k in (a, b):
                T1, T2 = workcell.tool_poses(q[k])
                poses.append(T1.actInv(T2))
            length = np.linalg.norm(poses[1].translation - poses[0].translation)
            angle = np.linalg.norm(pin.log3(poses[0].rotation.T @ poses[1].rotation))
            asked = max(
                length / task.get("linear_speed", 0.1), angle / task.get("angular_speed", 0.5)
            )
            out.append(asked / (t[b] - t[a]))
    return out


def bodies(args) -> list[tuple[str, dict]]:
    out = [] if args.cells_only else [
        (name, json.loads((EXAMPLES / f"{name}.json").read_text())) for name in NAMES
    ]
    if args.cells or args.load:
        import bench_cells
        import cells

        if args.load:
            built = [bench_cells._cell(d) for d in json.loads(args.load.read_text())]
        else:
            built = bench_cells.generate(cells.PAIRS, args.cells, args.seed)
        out += [(c.label, c.request) for c in built if c.expected == "succeeded"]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cells", type=int, default=0, help="cells per pair of the benchmark")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--modes", default="pinv,hqp")
    parser.add_argument("--load", type=Path, default=None, help="cells saved by bench_cells")
    parser.add_argument("--cells-only", action="store_true", help="skip the examples")
    parser.add_argument("--no-cost", action="store_true", help="skip the jerk-cost runs")
    args = parser.parse_args()
    print(
        f"{'request':34s} {'mode':5s} {'status':9s} {'dur s':>7s} {'v':>6s} {'a':>6s} {'j':>6s} "
        f"{'T/T* ':>6s} {'T/T* j':>6s} {'timing':>6s} {'leg speeds':>10s}"
    )
    worst = np.zeros(3)
    for name, body in bodies(args):
        for mode in args.modes.split(","):
            request_body = {**body, "mode": mode}
            request = schemas.PlanRequest.model_validate(request_body)
            trajectory = plan(request)
            ratios = worst_ratios(request_body, trajectory)
            worst = np.maximum(worst, ratios)
            cost = None if args.no_cost else jerk_cost(request_body)
            share = timing_share(request)
            speeds = leg_speeds(request_body, trajectory)
            shown_cost = f"{cost[0]:6.3f} {cost[1]:6.3f}" if cost else f"{'-':>6s} {'-':>6s}"
            shown_speeds = f"{min(speeds):.3f}-{max(speeds):.3f}" if speeds else "-"
            print(
                f"{name:34s} {mode:5s} {trajectory.status:9s} "
                f"{trajectory.points[-1].time_from_start:7.3f} {ratios[0]:6.3f} {ratios[1]:6.3f} "
                f"{ratios[2]:6.3f} {shown_cost} {share:6.1%} {shown_speeds:>10s}",
                flush=True,
            )
    print(f"worst over all: velocity {worst[0]:.4f}, acceleration {worst[1]:.4f}, jerk {worst[2]:.4f}")


if __name__ == "__main__":
    main()
