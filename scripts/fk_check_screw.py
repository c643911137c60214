"""The nut-on-bolt screw (examples/screw_nut_bolt.json) posted to a live `make run PORT=8130`
in both modes, its returned samples checked by pinocchio FK on example-robot-data's UR5 URDF
(not the solver's workcell): the screw's samples on the commanded helix (the rotation about
the axis read from each sample, the position the helix puts there), the advance of
pitch x turns, the joint limits, the speeds by finite differences, the thread rate, rest at
the end. Run: .venv/bin/python scripts/fk_check_screw.py"""

import json
import math

import httpx
import numpy as np
import pinocchio as pin

from fk_reference import model, relative_poses  # noqa: E402

body = json.load(open("examples/screw_nut_bolt.json"))

screw = body["tasks"][-1]
axis = np.array([screw["axis"].get(k, 0.0) for k in "xyz"], dtype=float)
point = np.array([screw["point"].get(k, 0.0) for k in "xyz"], dtype=float)
lead = screw["pitch"] / (2 * math.pi)
for mode in ("pinv", "hqp"):
    t = httpx.post("http://127.0.0.1:8130/v1/plan", json={**body, "mode": mode}, timeout=60).json()
    Q = np.array([p["positions"] for p in t["points"]])
    V = np.array([p["velocities"] for p in t["points"]])
    T = np.array([p["time_from_start"] for p in t["points"]])
    rel = relative_poses(body, Q)
    first = t["segments"][-1]["start_index"]
    start = rel[first]
    thetas, deviation, previous = [], 0.0, 0.0
    for r in rel[first:]:
        turn = pin.log3(r.rotation @ start.rotation.T)  # rotation about the axis so far
        theta = float(turn @ axis)
        theta += 2 * math.pi * round((previous - theta) / (2 * math.pi))  # unwrapped
        previous = theta
        thetas.append(theta)
        R = pin.AngleAxis(theta, axis).matrix()
        on_helix = point + R @ (start.translation - point) + lead * theta * axis
        deviation = max(deviation, float(np.linalg.norm(r.translation - on_helix)))
    advance = float(axis @ (rel[-1].translation - start.translation))
    lower, upper = np.tile(model.lowerPositionLimit, 2), np.tile(model.upperPositionLimit, 2)
    excess = max(0.0, float(np.max(np.maximum(Q - upper, lower - Q))))
    fd = np.abs(np.diff(Q, axis=0) / np.diff(T)[:, None]).max(axis=0)
    rate = np.abs(np.diff(thetas) / np.diff(T[first:])).max()
    print(f"{mode}: {t['status']}, {len(Q)} samples, screw from sample {first}")
    print(f"  turned {thetas[-1] / (2 * math.pi):.5f} turns (asked {screw['turns']}), advanced "
          f"{advance * 1e3:.4f} mm (asked {screw['pitch'] * screw['turns'] * 1e3:.4f} mm)")
    print(f"  max distance from the helix {deviation:.2e} m; thread rate at most {rate:.4f} rad/s "
          f"(asked {screw['angular_speed']})")
    print(f"  joint limits: worst excess {excess:.2e} rad; finite-difference speed / URDF limit, "
          f"worst {float(np.max(fd / np.tile(model.velocityLimit, 2))):.3f}; "
          f"at rest at the end: {float(np.abs(V[-1]).max()):.1e}")
