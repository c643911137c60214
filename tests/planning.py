"""Helpers for planner tests: the example requests and forward kinematics of results."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np

import schemas
from solver.convert import workcell_from_schema
from solver.jacobians import KinematicState
from solver.plan import plan

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def example(name: str) -> dict:
    return json.loads((EXAMPLES / f"{name}.json").read_text())


LONG_PLAN_STEPS = 4300  # integration steps of long_plan() (4,386 samples), at least


def long_plan() -> dict:
    """A plan that keeps a worker busy for seconds (the screw sampled at 3 ms: 2 s of compute
    on a fast machine), for tests that need one in flight. On a server started with SLOW it
    lasts at least LONG_PLAN_STEPS x STEP_PAUSE, however fast the machine."""
    return {**example("screw_nut_bolt"), "timing": {"sample_period": 0.003}}


# The planner sleeps STEP_PAUSE s after each integration step on a server started with SLOW
# (TANDEM_TEST_STEP_PAUSE, a test setting no request reaches): long_plan() then takes 2.15 s
# at least, so a test that needs a plan in flight is long by the plan's size, not by the
# machine's speed.
STEP_PAUSE = 0.0005
SLOW = {"TANDEM_TEST_STEP_PAUSE": str(STEP_PAUSE)}


def run(body: dict) -> schemas.Trajectory:
    return plan(schemas.PlanRequest.model_validate(copy.deepcopy(body)))


def positions(trajectory: schemas.Trajectory) -> np.ndarray:
    return np.array([p.positions for p in trajectory.points])


def relative_poses(body: dict, trajectory: schemas.Trajectory):
    """T_R at every returned sample, by forward kinematics."""
    workcell = workcell_from_schema(schemas.Workcell.model_validate(body["workcell"]))
    return [KinematicState(workcell, q).relative_pose.copy() for q in positions(trajectory)]


def tool_poses(body: dict, trajectory: schemas.Trajectory):
    workcell = workcell_from_schema(schemas.Workcell.model_validate(body["workcell"]))
    return [tuple(T.copy() for T in KinematicState(workcell, q).tool_poses) for q in positions(trajectory)]


def point_to_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + t * ab)))


def walled_approach(mode: str = "hqp", solver: str = "proxqp") -> dict:
    """The square's arms asked to bring their parts together through a wall between them: an
    approach the wall blocks (hqp creeps along it and fails as unreachable; pinv, whose
    avoidance is a criterion, not a bound, fails in collision)."""
    body = example("square_two_ur5")
    body.update(mode=mode, solver=solver)
    body["workcell"]["obstacles"] = [
        {"type": "box", "pose": {"position": {"x": 0.5, "y": 0.0, "z": 0.4}},
         "size": {"x": 0.05, "y": 2.0, "z": 1.2}}
    ]
    body["tasks"] = [{"type": "approach", "target": {"position": {"x": 0.0, "y": 0.0, "z": 0.05},
                                                     "orientation": {"x": 0, "y": 1, "z": 0, "w": 0}}}]
    body["secondary"]["obstacle_avoidance"] = True
    return body
