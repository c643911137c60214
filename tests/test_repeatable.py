"""The same request gives the same trajectory, bit for bit, on one machine and backend
(API.md), whatever a worker planned before it and however busy the server is: a set of
succeeded and failed plans (hqp on each backend, and pinv) posted 5 times each, interleaved,
four at a time, to a live server with 2 planning workers. And requests that used to grind to
the deadline answer at once."""

from __future__ import annotations

import concurrent.futures
import hashlib
import json
import random
import subprocess
import sys
from pathlib import Path

import httpx
import numpy as np
import pytest
from proxsuite import proxqp

import schemas
from live import LiveServer
from planning import example, walled_approach
from solver.errors import InvalidInput
from solver.plan import plan
from solver.resolve import hqp
from solver.resolve.hqp import HierarchicalQP

ROUNDS = 5


def _variant(name: str, **change) -> dict:
    body = example(name)
    body.update(change)
    return body


def _folded(self_clearance) -> dict:
    """The folded arm (its wrist pulled into its upper arm) in hqp on proxqp, with or without
    the self clearance: steps whose level QPs proxqp solves or gives up on (its iteration
    bound) depending on what its heap holds."""
    body = _variant("folded_arm_two_ur5", mode="hqp")
    body["secondary"] = {**body["secondary"], "self_clearance": self_clearance}
    return body


REQUESTS = {
    "square, pinv": (_variant("square_two_ur5", mode="pinv"), "succeeded"),
    "folded arm, hqp on proxqp": (_folded(False), "succeeded"),
    "square, hqp on osqp": (_variant("square_two_ur5", mode="hqp", solver="osqp"), "succeeded"),
    "reversal then mate, hqp on proxqp": (
        _variant("reversal_then_mate", mode="hqp", solver="proxqp"), "succeeded"),
    "walled approach, hqp on proxqp": (walled_approach("hqp", "proxqp"), "failed"),
    "walled approach, hqp on daqp": (walled_approach("hqp", "daqp"), "failed"),
    "walled approach, pinv": (walled_approach("pinv"), "failed"),
}


def _answer(url: str, name: str) -> tuple[str, str]:
    response = httpx.post(url + "/v1/plan", json=REQUESTS[name][0], timeout=600)
    assert response.status_code == 200, response.text[:500]
    trajectory = response.json()
    trajectory["metrics"].pop("compute_time")  # the one field that is the clock's
    return name, json.dumps(trajectory, sort_keys=True)


def test_the_same_request_gives_the_same_points_whatever_ran_before():
    order = []
    for round_ in range(ROUNDS):
        names = list(REQUESTS)
        random.Random(round_).shuffle(names)
        order += names
    answers: dict[str, set[str]] = {name: set() for name in REQUESTS}
    # The deadline far beyond any plan here (30 s was hit beside a CPU load): no test here is
    # about the deadline, and a 504 would hide the answer the test compares
    with LiveServer(TANDEM_PLAN_THREADS="2", TANDEM_QUEUE_SIZE="8", TANDEM_DEADLINE="600") as live:
        with concurrent.futures.ThreadPoolExecutor(4) as pool:
            for name, answer in pool.map(lambda n: _answer(live.url, n), order):
                answers[name].add(answer)
    for name, (_, status) in REQUESTS.items():
        assert len(answers[name]) == 1, f"{name}: {len(answers[name])} different answers"
        trajectory = json.loads(next(iter(answers[name])))
        assert trajectory["status"] == status, (name, trajectory.get("reason"))
    failed = [json.loads(next(iter(answers[n]))) for n, (_, s) in REQUESTS.items() if s == "failed"]
    print("\n[figure] " + "; ".join(f"{t['mode']} {t['failure']['kind']}, {len(t['points'])} points"
                                    for t in failed))


@pytest.mark.parametrize("field", ["self_clearance", "arm_clearance"])
@pytest.mark.parametrize("mode", ["pinv", "hqp"])
def test_a_clearance_no_arm_can_keep_is_refused_naming_the_field(mode, field):
    """999 m between the links of one arm, or 625 m between the arms (schemathesis cases that
    ground to a 504): no two bodies of these UR5s are ever that far apart, so the request is a
    422 before planning."""
    body = walled_approach(mode)
    body["secondary"].update({field: 999.0 if field == "self_clearance" else 625.0,
                              "self_motion": "constrained"})
    with pytest.raises(InvalidInput) as refused:
        plan(schemas.PlanRequest.model_validate(body))
    assert refused.value.loc == ("secondary", field) and "can never hold" in str(refused.value)


@pytest.mark.parametrize("solver", ["proxqp", "daqp"])
def test_a_blocked_approach_fails_as_unreachable_within_two_stall_windows(solver):
    """hqp keeps the wall as a hard bound and creeps along it: it fails once a stall window
    (2 s of plan time, 200 steps) closes under 5 % of what it commanded, decided within two
    windows, whatever the machine's speed."""
    steps: list[int] = []
    trajectory = plan(schemas.PlanRequest.model_validate(walled_approach("hqp", solver)),
                      progress=lambda progress: steps.append(progress.steps))
    assert trajectory.status == "failed" and trajectory.failure.kind == "unreachable"
    assert "commanded rate" in trajectory.reason
    assert max(steps) <= 2 * 200


def _digest(trajectory: schemas.Trajectory) -> str:
    answer = trajectory.model_dump(mode="json")
    answer["metrics"].pop("compute_time")
    return hashlib.sha1(json.dumps(answer, sort_keys=True).encode()).hexdigest()


_FRESH = """
import sys
sys.path.insert(0, "tests")
import schemas, test_repeatable as t
from solver.plan import plan
print(t._digest(plan(schemas.PlanRequest.model_validate(t._folded(False)))))
"""


def _heap_shifted(count: int) -> list:
    """Blocks of assorted sizes (and a proxsuite QP) left alive on the heap: the next QPs'
    workspaces land elsewhere."""
    return [proxqp.dense.QP(4 + count % 9, 0, 3)] + [np.empty(1 + 7 * k) for k in range(count)]


def test_the_folded_arm_plans_the_same_as_in_a_fresh_process_whatever_ran_before():
    """proxqp's rounding, and whether it converges within its iteration bound on a hard step
    of the folded arm, follow where its workspace sits on the heap: the level's answer must
    not (hqp polishes proxqp's and DAQP's answers alike to the exact optimum of their active
    set). The same request here, after others and with the heap shifted, and in a fresh
    process gives the same bytes."""
    root = Path(__file__).resolve().parent.parent
    fresh = subprocess.run([sys.executable, "-c", _FRESH], cwd=root, capture_output=True,
                           text=True, timeout=300, check=True).stdout.split()[-1]
    body = _folded(False)
    answers, kept = set(), []
    for k in range(6):
        if k % 3 == 2:  # what a worker planned before: another request
            plan(schemas.PlanRequest.model_validate(_variant("square_two_ur5", mode="hqp")))
        kept += _heap_shifted(k)
        answers.add(_digest(plan(schemas.PlanRequest.model_validate(body))))
    assert answers == {fresh}, f"{len(answers | {fresh})} different answers"


def test_a_level_qp_has_one_answer_whether_proxqp_converges_or_daqp_answers(monkeypatch):
    """Every level QP of the folded arm's plan, answered by proxqp (polished), then as where
    proxqp stops at its iteration bound (which heaps it does that on is not ours to choose)
    and DAQP answers: the same bits."""
    qps = []
    solve = HierarchicalQP._qp

    def recorded(self, *qp):
        qps.append(tuple(np.array(a, copy=True) for a in qp))
        return solve(self, *qp)

    monkeypatch.setattr(HierarchicalQP, "_qp", recorded)
    plan(schemas.PlanRequest.model_validate(_folded(False)))
    monkeypatch.undo()
    solver = HierarchicalQP("proxqp")
    converged = [solver._qp(*qp) for qp in qps]
    monkeypatch.setattr(hqp, "_proxqp", lambda *qp: None)
    differ = [k for k, qp in enumerate(qps) if solver._qp(*qp).tobytes() != converged[k].tobytes()]
    assert not differ, f"{len(differ)} of {len(qps)} level QPs: {differ[:10]}"
