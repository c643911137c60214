"""Cost of one J_R + SVD evaluation for two UR5s, beside pinocchio's raw two-frame-Jacobian
cost in the same process. Run: make bench (or python bench/bench_jacobian.py)."""

from __future__ import annotations

import timeit

import numpy as np
import pinocchio as pin

import schemas
from solver.convert import workcell_from_schema
from solver.jacobians import KinematicState, relative_jacobian_from_u_chain
from solver.linalg import damped_pseudo_inverse

REPEAT, NUMBER = 7, 2000


def two_ur5():
    robots = [
        {"name": "left", "description": {"catalog": "ur5"}, "tool": {"position": {"z": 0.1}}},
        {"name": "right", "description": {"catalog": "ur5"}, "base": {"position": {"x": 1.2}, "orientation": {"z": 1.0, "w": 0.0}}, "tool": {"position": {"z": 0.1}}},
    ]
    return workcell_from_schema(schemas.Workcell(robots=robots))


def best_microseconds(statement) -> float:
    return min(timeit.repeat(statement, repeat=REPEAT, number=NUMBER)) / NUMBER * 1e6


def main() -> None:
    wc = two_ur5()
    model, data = wc.model, wc.data
    q = np.array([0.3, -1.2, 1.4, -0.5, 1.1, 0.2] * 2)
    f1, f2 = wc.tool_frame_ids
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def raw_two_frame_jacobians():
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacement(model, data, f1)
        pin.updateFramePlacement(model, data, f2)
        pin.getFrameJacobian(model, data, f1, lwa)
        pin.getFrameJacobian(model, data, f2, lwa)

    def relative_jacobian():
        KinematicState(wc, q).relative_jacobian()

    def relative_jacobian_and_svd():
        J = damped_pseudo_inverse(KinematicState(wc, q).relative_jacobian())
        J.projector

    def svd_only(J=KinematicState(wc, q).relative_jacobian()):
        np.linalg.svd(J, full_matrices=False)

    def u_chain():
        relative_jacobian_from_u_chain(wc, q)

    raw = best_microseconds(raw_two_frame_jacobians)
    rows = [
        ("pinocchio: joint Jacobians + two frame Jacobians (raw)", raw),
        ("tandem: J_R fast path (pinocchio + relative twist)", best_microseconds(relative_jacobian)),
        ("tandem: J_R + damped pseudo-inverse (compiled SVD) and projector", best_microseconds(relative_jacobian_and_svd)),
        ("numpy: SVD of a 6x12 alone", best_microseconds(svd_only)),
        ("tandem: J_R from the paper's U_i chain (reference path)", best_microseconds(u_chain)),
    ]
    print(f"two UR5s (N = {wc.dof}), best of {REPEAT} x {NUMBER} calls")
    print(f"{'evaluation':60s} {'us/call':>9s} {'x raw':>7s}")
    for name, us in rows:
        print(f"{name:60s} {us:9.2f} {us / raw:7.2f}")


if __name__ == "__main__":
    main()
