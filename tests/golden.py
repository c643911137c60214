"""Recorded trajectories of every example in every mode and backend, the reference a
refactoring of the solver must reproduce (issue 12: "behaviour stays the same").

`python tests/golden.py [example/variant ...]` records them (or only those named) into
tests/data/golden.npz from the code as it is; run it only when a change of behaviour is
intended, and say so in the commit.

Tolerance. Repeats on one machine are bit for bit (tests/test_repeatable.py); across CPUs
they are not: numpy's OpenBLAS picks its kernels per CPU, so the last bits of every product
differ. pinv is a chain of SVDs and products with no decision at a threshold, and stays
within 3e-12 (rad, s). hqp decides at its solvers' tolerance EPSILON = 1e-7 (a bound taken
active within it, a QP solved to it, the closed form kept when it keeps the bounds to it):
another CPU's last bits can tip such a decision, which moves that step's answer by up to
EPSILON, and the joint path keeps the offset (the null space does not pull it back; TOPP-RA's
times follow the path). Measured sensitivity, max |now - recorded| / EPSILON over the
examples under this machine's kernels, OPENBLAS_CORETYPE=Sandybridge and =Prescott (Haswell,
Sandybridge and Katmai kernels; positions and times): daqp 0.6, proxqp 52 (polished to its
active set, or answered by DAQP where it stops short: which of the two answers a degenerate
level can flip with the last bits), osqp (ADMM, unpolished) 19. The tolerance is 50 EPSILON
on daqp and 200 EPSILON on proxqp and osqp: four times the worst seen, or more. A real change of behaviour is far
above it: position_gain changed by 1 % moves the screw by 740 EPSILON and the reversal by
11,000 EPSILON on every backend, and pinv's square by 170 times its tolerance."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from planning import example, run  # noqa: E402

GOLDEN = Path(__file__).resolve().parent / "data" / "golden.npz"
EXAMPLES = ("square_two_ur5", "screw_nut_bolt", "reversal_then_mate")
VARIANTS = {"pinv": {"mode": "pinv"}, "pinv-projected": {"mode": "pinv", "secondary": {"self_motion": "projected"}},
            "hqp-daqp": {"mode": "hqp", "solver": "daqp"}, "hqp-proxqp": {"mode": "hqp", "solver": "proxqp"},
            "hqp-osqp": {"mode": "hqp", "solver": "osqp"}}
EPSILON = 1e-7  # hqp's solver tolerance (solver/resolve/hqp.py: HierarchicalQP, ACTIVE_TOLERANCE)
TOLERANCE = {"pinv": 1e-9, "pinv-projected": 1e-9, "hqp-daqp": 50 * EPSILON,
             "hqp-proxqp": 200 * EPSILON, "hqp-osqp": 200 * EPSILON}  # rad and s, per sample


def request(name: str, variant: str) -> dict:
    body = example(name)
    change = VARIANTS[variant]
    body.update({k: v for k, v in change.items() if k != "secondary"})
    if "secondary" in change:
        body["secondary"] = {**body.get("secondary", {}), **change["secondary"]}
    return body


def arrays(name: str, variant: str) -> dict[str, np.ndarray]:
    trajectory = run(request(name, variant))
    key = f"{name}/{variant}"
    return {f"{key}/status": np.array(trajectory.status),
            f"{key}/times": np.array([p.time_from_start for p in trajectory.points]),
            f"{key}/positions": np.array([p.positions for p in trajectory.points])}


def record(only: list[str]) -> None:
    """Record every example and variant, or only the `example/variant` keys given (the others
    keep the recording made on another CPU, which the tolerance is checked against)."""
    recorded: dict[str, np.ndarray] = {}
    if only and GOLDEN.exists():
        with np.load(GOLDEN) as data:
            recorded = {key: data[key] for key in data.files}
    for name in EXAMPLES:
        for variant in VARIANTS:
            if not only or f"{name}/{variant}" in only:
                recorded.update(arrays(name, variant))
    GOLDEN.parent.mkdir(exist_ok=True)
    np.savez_compressed(GOLDEN, **recorded)
    print(f"recorded {len(only) or len(recorded) // 3} trajectories into {GOLDEN}")


if __name__ == "__main__":
    record(sys.argv[1:])
