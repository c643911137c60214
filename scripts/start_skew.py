#!/usr/bin/env python3
"""How far apart the two arms' starts may be: plan an example, start arm 2 late by d (it holds
its start meanwhile, as a controller that has not begun would), and measure the largest error
of the relative pose T_R against the on-time trajectory, both read through the quintic a
joint_trajectory_controller interpolates between samples.

    .venv/bin/python scripts/start_skew.py [example] [--delays 1 2 5 10 20]   (ms)"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
from scipy.interpolate import BPoly

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import schemas  # noqa: E402
from solver.convert import workcell_from_schema  # noqa: E402
from solver.jacobians import KinematicState  # noqa: E402
from solver.plan import plan  # noqa: E402


def _quintic(trajectory: schemas.Trajectory) -> tuple[BPoly, float]:
    t = np.array([p.time_from_start for p in trajectory.points])
    data = np.stack(
        [[p.positions, p.velocities, p.accelerations] for p in trajectory.points], axis=1
    )  # (3, M, N) -> per sample (M, 3, N)
    return BPoly.from_derivatives(t, np.transpose(data, (1, 0, 2))), float(t[-1])


def relative_errors(name: str, delays_ms: list[float], step: float = 1e-3) -> list[tuple]:
    body = json.loads((ROOT / "examples" / f"{name}.json").read_text())
    request = schemas.PlanRequest.model_validate(body)
    trajectory = plan(request)
    assert trajectory.status == "succeeded", trajectory.reason
    workcell = workcell_from_schema(request.workcell)
    curve, duration = _quintic(trajectory)
    second = workcell.arm_slices[1]
    times = np.arange(0.0, duration + max(delays_ms) * 1e-3 + step, step)
    on_time = curve(np.clip(times, 0.0, duration))
    reference = [KinematicState(workcell, q).relative_pose for q in on_time]
    rows = []
    for delay in delays_ms:
        late = on_time.copy()
        late[:, second] = curve(np.clip(times - delay * 1e-3, 0.0, duration))[:, second]
        position = orientation = 0.0
        for q, wanted in zip(late, reference):
            error = wanted.actInv(KinematicState(workcell, q).relative_pose)
            position = max(position, float(np.linalg.norm(error.translation)))
            orientation = max(orientation, float(np.linalg.norm(pin.log3(error.rotation))))
        rows.append((delay, position, orientation))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("example", nargs="?", default="screw_nut_bolt")
    parser.add_argument("--delays", type=float, nargs="+", default=[1, 2, 5, 10, 20])
    arguments = parser.parse_args()
    rows = relative_errors(arguments.example, arguments.delays)
    print(f"{arguments.example}: arm 2 starting late by d")
    print("   d (ms)   max |position error| (mm)   max |orientation error| (deg)")
    for delay, position, orientation in rows:
        print(f"{delay:9.1f}   {position * 1e3:26.3f}   {np.degrees(orientation):29.3f}")
    slope = max(position / (delay * 1e-3) for delay, position, _ in rows)  # m per s of skew
    for tolerance in (0.1e-3, 0.5e-3, 1e-3):
        print(f"for {tolerance * 1e3:.1f} mm: the starts within {tolerance / slope * 1e3:.2f} ms")


if __name__ == "__main__":
    main()
