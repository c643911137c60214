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


def long_plan() -> dict:
    """A plan that keeps a worker busy for seconds (the screw sampled at 3 ms: ~2.5 s here), for
    tests that need one in flight."""
    return {**example("screw_nut_bolt"), "timing": {"sample_period": 0.003}}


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
