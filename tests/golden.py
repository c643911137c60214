"""Recorded trajectories of every example in every mode and backend, the reference a
refactoring of the solver must reproduce (issue 12: "behaviour stays the same").

`python tests/golden.py` records them into tests/data/golden.npz from the code as it is; run it
only when a change of behaviour is intended, and say so in the commit."""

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


def record() -> None:
    recorded: dict[str, np.ndarray] = {}
    for name in EXAMPLES:
        for variant in VARIANTS:
            recorded.update(arrays(name, variant))
    GOLDEN.parent.mkdir(exist_ok=True)
    np.savez_compressed(GOLDEN, **recorded)
    print(f"recorded {len(recorded) // 3} trajectories into {GOLDEN}")


if __name__ == "__main__":
    record()
