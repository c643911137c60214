"""Before reporting ready: build every catalog model, evaluate one workcell, plan short
tasks of every type in both modes with every secondary criterion, and take the singular
fallback once, so the compiled step kernels (numba, beside the tasks, the limits and the
HQP) are loaded, or compiled once into NUMBA_CACHE_DIR, before a request waits on them: a
request that compiled one would stall on it, and fail where the cache is read-only (the
image). tests/test_warmup.py holds that true."""

from __future__ import annotations

import schemas
from solver.catalog import CATALOG, catalog_chain
from solver.kinematics import evaluate_kinematics

_UR5_PAIR = [
    {"name": "left", "description": {"catalog": "ur5"}, "tool": {"position": {"z": 0.1}}},
    {
        "name": "right",
        "description": {"catalog": "ur5"},
        "tool": {"position": {"z": 0.1}},
        "base": {"position": {"x": 1.0}, "orientation": {"x": 0, "y": 0, "z": 1, "w": 0}},
    },
]
_START = [
    -0.5849,
    -2.1354,
    2.1444,
    -0.0091,
    0.9859,
    -1.5708,
    -0.5849,
    -2.1354,
    2.1444,
    -0.0091,
    0.9859,
    1.5708,
]
_FLIPPED = {"x": 0.0, "y": 1.0, "z": 0.0, "w": 0.0}
_SIDEWAYS = {"x": 0.0, "y": 0.7071068, "z": 0.0, "w": 0.7071068}  # tool 1 at _START


def _warm_plans() -> list[schemas.PlanRequest]:
    """Short plans with every task type (a carry last): both modes with every secondary
    criterion, and hqp with none (the default request, its closed form compiled apart)."""
    workcell = {
        "robots": _UR5_PAIR,
        "obstacles": [{"type": "sphere", "center": {"x": 0.5, "y": 0.4, "z": 0.5}, "radius": 0.05}],
    }
    tasks = [
        {
            "type": "approach",
            "target": {"position": {"x": 0.0, "y": 0.0, "z": 0.23}, "orientation": _FLIPPED},
        },
        {
            "type": "move",
            "waypoints": [{"position": {"x": 0.0, "y": 0.01, "z": 0.23}, "orientation": _FLIPPED}],
        },
        {
            "type": "screw",
            "axis": {"x": 0, "y": 0, "z": -1},
            "point": {"x": 0, "y": 0.01, "z": 0},
            "pitch": 0.0015,
            "turns": 0.02,
        },
        {  # the part carried 1 cm up, from about where tool 1 starts
            "type": "carry",
            "waypoints": [{"position": {"x": 0.38, "y": 0.0, "z": 0.36}, "orientation": _SIDEWAYS}],
        },
    ]
    secondary = {
        "joint_limit_avoidance": True,
        "obstacle_avoidance": True,
        "arm_clearance": True,
        "self_clearance": 0.01,
        "posture": True,
        "absolute": [
            {"robot": 2, "type": "pointing", "axis": {"x": 1.0}, "world_axis": {"z": 1.0}}
        ],
    }
    return [
        schemas.PlanRequest.model_validate(
            {
                "workcell": workcell,
                "start": _START,
                "tasks": tasks,
                "mode": mode,
                "solver": "daqp",
                "secondary": secondary,
            }
        )
        for mode in ("pinv", "hqp")
    ] + [
        schemas.PlanRequest.model_validate(
            {"workcell": workcell, "start": _START, "tasks": tasks, "mode": "hqp"}
        )
    ]


_WARMED: set[str] = set()  # what this process (or the fork server it came from) has warmed


def warm_kinematics() -> None:
    if "kinematics" in _WARMED:
        return
    for name in CATALOG:
        catalog_chain(name)
    robots = [
        {"name": "a", "description": {"catalog": "ur5"}},
        {"name": "b", "description": {"catalog": "ur5"}, "base": {"position": {"x": 1.0}}},
    ]
    evaluate_kinematics(
        schemas.KinematicsRequest.model_validate(
            {"workcell": {"robots": robots}, "positions": [0.1] * 12}
        )
    )
    _WARMED.add("kinematics")


def warm_up() -> None:
    if "plan" in _WARMED:  # a worker forked from the warm fork server (service.preload)
        return
    import numpy as np

    from schemas.scene import SceneRequest
    from solver.linalg import damped_pseudo_inverse
    from solver.plan import plan  # the planner's imports: only the planning workers need them
    from solver.scene import build_scene

    warm_kinematics()
    for request in _warm_plans():
        trajectory = plan(request)
    # The viewer's scene of the last: its closest approaches, of every kind.
    body = {
        "request": request.model_dump(mode="json"),
        "trajectory": trajectory.model_dump(mode="json"),
    }
    build_scene(SceneRequest.model_validate(body))
    # The singular fallback (an SVD), which regular plans rarely reach.
    damped_pseudo_inverse(np.zeros((6, 12)))
    _WARMED.add("plan")
