"""The changed plan (reversal_then_mate, hqp on proxqp) posted to a live `make run PORT=8130`,
its returned samples checked by pinocchio FK on example-robot-data's UR5 URDF: goals, the
straight move, joint and speed limits, rest. Run: .venv/bin/python scripts/fk_check_returned.py"""
import json
import numpy as np, pinocchio as pin, httpx
from fk_reference import model, relative_poses, se3
body = json.load(open("examples/reversal_then_mate.json")); body.update(mode="hqp", solver="proxqp")
t = httpx.post("http://127.0.0.1:8130/v1/plan", json=body, timeout=60).json()
print("status", t["status"], "points", len(t["points"]))
Q = np.array([p["positions"] for p in t["points"]]); V = np.array([p["velocities"] for p in t["points"]])
T = np.array([p["time_from_start"] for p in t["points"]])
rel = relative_poses(body, Q)
goal = se3(body["tasks"][1]["waypoints"][0])
err = pin.log6(goal.actInv(rel[-1])).vector
print("end: %.2e m, %.2e rad from the move's goal" % (np.linalg.norm(err[:3]), np.linalg.norm(err[3:])))
first_end = t["segments"][0]["end_index"]
g0 = se3(body["tasks"][0]["target"]); e0 = pin.log6(g0.actInv(rel[first_end])).vector
print("approach end (sample %d): %.2e m, %.2e rad from its target" % (first_end, np.linalg.norm(e0[:3]), np.linalg.norm(e0[3:])))
# the move: straight line from the approach end to the goal, orientation held
a, b = rel[first_end].translation, goal.translation
dev = [np.linalg.norm(np.cross(r.translation - a, b - a)) / np.linalg.norm(b - a) for r in rel[first_end:]]
print("move: max distance from the straight line %.2e m" % max(dev))
lower, upper = model.lowerPositionLimit, model.upperPositionLimit
print("joint limits: worst excess %.2e rad" % max(0.0, float(np.max(np.maximum(Q - np.tile(upper, 2), np.tile(lower, 2) - Q)))))
fd = np.abs(np.diff(Q, axis=0) / np.diff(T)[:, None]).max(axis=0)
print("finite-difference speed / URDF limit, worst: %.3f" % float(np.max(fd / np.tile(model.velocityLimit, 2))))
print("ends at rest:", float(np.abs(V[-1]).max()))
