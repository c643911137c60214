"""The deadline holds everywhere, timing included: against a live server, a valid plan that
needs far longer than the deadline is a 504 within a second of it, and its thread is free
again at once (the next request plans); in process, a deadline that runs out while the path
is being timed stops the timing within a second."""

from __future__ import annotations

import time

import httpx

from live import LiveServer, peak_rss_kib, work_in_flight
from planning import example

DEADLINE = 1.5
# The planner sleeps this long after each step (TANDEM_TEST_STEP_PAUSE): the 40-turn screw's
# ~6,000 steps to its collision then last 12 s at least on any machine, far beyond DEADLINE
STEP_PAUSE = "0.002"


def test_a_40_turn_screw_is_a_504_within_a_second_of_the_deadline_and_frees_its_thread():
    long_screw = example("screw_nut_bolt")
    long_screw["tasks"][1]["turns"] = 40.0  # ~250 s of thread
    # Fails before its first step (the parts 4 m apart), in the one planning thread
    out_of_reach = {**example("square_two_ur5"), "tasks": [{"type": "approach", "target": {"position": {"z": 4.0}}}]}
    with LiveServer(TANDEM_DEADLINE=str(DEADLINE), TANDEM_PLAN_THREADS="1", TANDEM_QUEUE_SIZE="1",
                    TANDEM_TEST_STEP_PAUSE=STEP_PAUSE) as server:
        with httpx.Client(base_url=server.url, timeout=DEADLINE + 20) as client:
            answer = client.post("/v1/plan", json=long_screw)
            assert answer.status_code == 504 and answer.headers["content-type"].startswith("application/problem+json")
            late = server.served_seconds(answer) - DEADLINE  # by the server's own clock
            assert 0.0 <= late <= 1.0, late
            # The one planning thread is free by the server's own account, and answers: had
            # the screw kept it, the next plan would wait behind it to its own 504
            assert work_in_flight(client.get("/metrics").text, "plan") == 0
            failed = client.post("/v1/plan", json=out_of_reach)
            assert failed.status_code == 200 and failed.json()["failure"]["cause"] == "reach", failed.text[:300]
        print(f"504 {late:.2f} s past the {DEADLINE:g} s deadline; peak RSS (server and workers) {peak_rss_kib(server.process.pid)[1] / 1024:.0f} MiB")


def test_a_trajectory_longer_than_the_point_cap_is_a_422_naming_the_sample_period():
    slow = example("square_two_ur5")
    slow["timing"] = {"sample_period": 0.001}  # ~700 samples of the square
    with LiveServer(TANDEM_MAX_POINTS="500") as server:
        answer = httpx.post(server.url + "/v1/plan", json=slow, timeout=60)
    assert answer.status_code == 422
    problem = answer.json()
    assert problem["errors"][0]["loc"] == ["body", "timing", "sample_period"] and "samples" in problem["errors"][0]["msg"]


def test_a_deadline_that_runs_out_during_timing_stops_it_within_a_second(monkeypatch):
    import schemas
    import solver.deliver
    from solver.errors import Deadline, DeadlineExceeded
    from solver.plan import plan

    long_screw = example("screw_nut_bolt")
    long_screw["tasks"][1]["turns"] = 20.0
    deadline = Deadline(None)
    time_segment = solver.deliver.time_segment

    def expiring(*args, **kwargs):  # the budget runs out 0.1 s into the timing
        if deadline.expires is None:
            deadline.expires, deadline.seconds = time.monotonic() + 0.1, 0.1
        return time_segment(*args, **kwargs)

    monkeypatch.setattr(solver.deliver, "time_segment", expiring)
    try:
        plan(schemas.PlanRequest.model_validate(long_screw), deadline)
        raise AssertionError("the plan ran to its end past its deadline")
    except DeadlineExceeded:
        late = time.monotonic() - deadline.expires
    assert 0.0 <= late <= 1.0, late


def test_the_recovery_estimate_is_a_rest_to_rest_time():
    """A start outside the limits is refused up front only when bringing it back would run
    past the step limit: 1.7 rad at a fast joint with a slow acceleration is 2 sqrt(e / a)."""
    import math as _math

    import schemas
    from solver.errors import InvalidInput
    from solver.plan import PlanLimits, prepare

    body = example("square_two_ur5")
    body["mode"] = "hqp"
    body["start"][0] = -2 * _math.pi - 1.7  # the left shoulder pan 1.7 rad below its limit
    body["timing"] = {"limits": [{"joint": "left/shoulder_pan_joint", "velocity": 700.0, "acceleration": 1.0}]}
    prepare(schemas.PlanRequest.model_validate(body), PlanLimits())  # 2 sqrt(1.7) = 2.6 s: accepted
    body["start"][0] = -900.0  # ~894 rad below, at the joint's own limits (3.15 rad/s): ~28,000 steps
    body["timing"] = {"limits": [{"joint": "left/shoulder_pan_joint", "velocity": 0.1, "acceleration": 1.0}]}  # ~8,900 s
    try:
        prepare(schemas.PlanRequest.model_validate(body), PlanLimits())
        raise AssertionError("a start 894 rad outside its limits was accepted")
    except InvalidInput as error:
        assert error.loc == ("start",)
