"""The tutorial case (examples/approach_screw_two_panda.json): two catalog Pandas facing each
other, approach then a screw, from a collision-free start, planned in both modes by a live
server. Checked with bench/cells.py's independent model (pinocchio and coal on the original
URDF and meshes): the start is clear, every sample within the limits, and the last sample's
T_R at the screw's end."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import httpx
import numpy as np
import pinocchio as pin
import pytest

from live import LiveServer

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))
import cells  # noqa: E402
from bench_cells import final_target  # noqa: E402

EXAMPLE = json.loads((ROOT / "examples" / "approach_screw_two_panda.json").read_text())


# s: these plans' time is not what is tested (a stretched hqp approach takes 14 s here, twice
# that beside a CPU load); the deadline stays out of the way on a machine twice as slow
DEADLINE = "600"


@pytest.fixture(scope="module")
def server():
    with LiveServer(TANDEM_DEADLINE=DEADLINE) as live:
        yield live


def _pair() -> cells.Pair:
    base = EXAMPLE["workcell"]["robots"][1]["base"]["position"]
    return cells.Pair("panda", "panda", base["x"], base["y"])


def test_the_tutorial_start_is_clear_and_inside_the_limits():
    pair, q0 = _pair(), np.array(EXAMPLE["start"])
    assert pair.arm_distance(q0) > 0.05
    assert pair.limit_margin(q0) > 0.05
    assert [r["description"] for r in EXAMPLE["workcell"]["robots"]] == [{"catalog": "panda"}] * 2


@pytest.mark.parametrize("mode", ["pinv", "hqp"])
def test_two_pandas_approach_then_screw_in_both_modes(server, mode):
    response = httpx.post(server.url + "/v1/plan", json={**EXAMPLE, "mode": mode}, timeout=float(DEADLINE) + 60)
    assert response.status_code == 200, response.text
    answer = response.json()
    assert answer["status"] == "succeeded", answer["reason"]
    pair = _pair()
    Q = np.array([p["positions"] for p in answer["points"]])
    assert np.all(Q >= pair.lower - 1e-9) and np.all(Q <= pair.upper + 1e-9)
    cell = cells.Cell(("panda", "panda"), "tutorial", "screw", 0, EXAMPLE)
    error = pin.log6(pair.relative(Q[-1]).inverse() * final_target(cell)).vector
    assert np.linalg.norm(error[:3]) < 2e-3 and np.linalg.norm(error[3:]) < 2e-2, error


@pytest.mark.parametrize("joint, beyond", [(3, 0.1), (5, -0.05), (10, 0.05)])
def test_after_a_recovery_hqp_keeps_every_limit(server, joint, beyond):
    """The tutorial started past one limit (joint 4's upper, joint 6's lower, the right
    arm's joint 4): the recovery brings it inside, then no sample crosses a limit of
    pinocchio's model of the original URDF by more than 1e-9 (it slides along them)."""
    pair = _pair()
    q0 = np.array(EXAMPLE["start"])
    q0[joint] = pair.upper[joint] + beyond if beyond > 0 else pair.lower[joint] + beyond
    body = {**EXAMPLE, "mode": "hqp", "start": q0.tolist()}
    answer = httpx.post(server.url + "/v1/plan", json=body, timeout=float(DEADLINE) + 60).json()
    assert answer["status"] == "succeeded", answer["reason"]
    assert answer["segments"][0]["task"] == -1  # the recovery
    Q = np.array([p["positions"] for p in answer["points"]])[answer["segments"][0]["end_index"]:]
    assert np.all(Q <= pair.upper + 1e-9) and np.all(Q >= pair.lower - 1e-9)
