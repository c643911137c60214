"""The square (examples/square_two_ur5.json) posted to a live `make run PORT=8130` in both
modes, as the example and with the relative task only, its returned samples checked by
pinocchio FK on example-robot-data's UR5 URDF: every sample on the commanded polyline (the
start then each waypoint in turn), each corner reached, the joint and speed limits, rest at
the end. Run: .venv/bin/python scripts/fk_check_square.py"""

import copy
import json

import httpx
import numpy as np
import pinocchio as pin

from fk_reference import model, relative_poses, se3  # noqa: E402

base_body = json.load(open("examples/square_two_ur5.json"))


def segment_distance(p, a, b):
    ab = b - a
    u = np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + u * ab)))


for mode in ("pinv", "hqp"):
    for label, secondary in (("the example", base_body["secondary"]), ("relative only", {})):
        body = {**copy.deepcopy(base_body), "mode": mode, "secondary": secondary}
        t = httpx.post("http://127.0.0.1:8130/v1/plan", json=body, timeout=60).json()
        Q = np.array([p["positions"] for p in t["points"]])
        V = np.array([p["velocities"] for p in t["points"]])
        T = np.array([p["time_from_start"] for p in t["points"]])
        rel = relative_poses(body, Q)
        corners = [rel[0].translation] + [se3(w).translation for w in body["tasks"][0]["waypoints"]]
        off = max(min(segment_distance(r.translation, a, b) for a, b in zip(corners[:-1], corners[1:]))
                  for r in rel)
        reached = max(min(np.linalg.norm(r.translation - c) for r in rel) for c in corners[1:])
        rotation = max(np.linalg.norm(pin.log3(rel[0].rotation.T @ r.rotation)) for r in rel)
        lower, upper = np.tile(model.lowerPositionLimit, 2), np.tile(model.upperPositionLimit, 2)
        excess = max(0.0, float(np.max(np.maximum(Q - upper, lower - Q))))
        fd = np.abs(np.diff(Q, axis=0) / np.diff(T)[:, None]).max(axis=0)
        print(f"{mode}, {label}: {t['status']}, {len(Q)} samples, {T[-1]:.3f} s; off the polyline "
              f"{off:.2e} m; each corner within {reached:.2e} m of a sample; orientation held to "
              f"{rotation:.2e} rad; joint-limit excess {excess:.1e}; FD speed / URDF limit "
              f"{float(np.max(fd / np.tile(model.velocityLimit, 2))):.3f}; at rest at the end "
              f"{float(np.abs(V[-1]).max()):.1e}")
