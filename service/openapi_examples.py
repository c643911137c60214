"""Example requests of the OpenAPI document, from the shipped examples (service/examples,
the repository's examples/): what /docs offers to try and generated clients show."""

from __future__ import annotations

import json
from functools import cache
from importlib import resources
from typing import Any

from fastapi.openapi.models import Example

# The plan examples, in the order /docs lists them (the square, the screw and the carry first).
PLAN_EXAMPLES = {
    "square_two_ur5": "Two UR5s: a square of relative waypoints",
    "screw_nut_bolt": "Two UR5s: approach, then screw the nut onto the bolt",
    "carry_box_two_ur5": "Two UR5s carry a 36 cm box up, over a sphere and down",
    "nut_bolt_parts": "The screw with the bolt and the nut given as shapes",
    "fixture_two_ur5": "The square beside a 2 cm peg (the arms' real geometry)",
    "folded_arm_two_ur5": "The left tool pulled to its own base (self-clearance)",
    "reversal_then_mate": "The reversal-then-mate case of the paper's fig. 1",
}


@cache
def _example(name: str) -> dict[str, Any]:
    return json.loads((resources.files("service") / "examples" / f"{name}.json").read_text())


def plan_examples() -> dict[str, Example]:
    return {
        name: {"summary": summary, "value": _example(name)}
        for name, summary in PLAN_EXAMPLES.items()
    }


def kinematics_examples() -> dict[str, Example]:
    return {
        "kinematics_two_ur5": {
            "summary": "Two UR5s at their start posture",
            "value": _example("kinematics_two_ur5"),
        }
    }


def scene_examples() -> dict[str, Example]:
    return {
        name: {
            "summary": f"{summary} (the workcell only; add a trajectory to play it)",
            "value": {"request": _example(name)},
        }
        for name, summary in list(PLAN_EXAMPLES.items())[:3]
    }


JOB_ID_EXAMPLES: dict[str, Example] = {
    "job": {
        "summary": "A job id, as POST /v1/jobs answers",
        "value": "4c1b2f0e9d8a47b6a5e3c2d1f0e9d8c7",
    }
}
