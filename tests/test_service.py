"""The service as other systems meet it: deadline, queue, body limit, problem+json for every
error, request ids, metrics, and a bad-input matrix that must never give a 500."""

from __future__ import annotations

import asyncio
import copy
import json
import logging
import math
import time

import httpx
import pytest
from in_process import ready_client
from live import READY_WITHIN
from planning import example

from service.app import create_app
from service.settings import Settings


def client_for(**settings):
    """The app with these settings, in process, once ready (a context manager)."""
    return ready_client(create_app(Settings(**settings)))


@pytest.fixture(scope="module")
def client():
    """The default settings (each app starts its worker processes: one app for the many cases)."""
    with client_for() as test_client:
        yield test_client


def post_json(client, path: str, body: dict):
    return client.post(path, content=json.dumps(body, allow_nan=True), headers={"content-type": "application/json"})


def test_deadline_is_a_504_and_the_worker_is_freed():
    # 1,300 steps paused 5 ms each: 6.5 s of work at least, on any machine
    with client_for(deadline=0.05, test_step_pause=0.005) as client:
        started = time.perf_counter()
        response = post_json(client, "/v1/plan", example("screw_nut_bolt"))
        assert response.status_code == 504
        assert response.headers["content-type"] == "application/problem+json"
        assert time.perf_counter() - started < 1300 * 0.005  # the work stopped at the deadline
        assert client.app.state.runner.in_flight == 0  # its place given back
        # Served again: ready, and the plan's worker alive (a 0.05 s deadline leaves no room
        # for asserting another answer's time on a busy machine).
        assert client.get("/readyz").status_code == 200
        assert all(worker.process.is_alive() for worker in client.app.state.runner._workers)


def example_kinematics() -> dict:
    body = example("square_two_ur5")
    return {"workcell": body["workcell"], "positions": body["start"]}


def test_full_queue_is_a_503_with_retry_after():
    app = create_app(Settings(plan_threads=1, queue_size=0))

    async def burst():
        transport = httpx.ASGITransport(app=app)
        async with app.router.lifespan_context(app):
            async with httpx.AsyncClient(transport=transport, base_url="http://tandem") as client:
                give_up = time.monotonic() + READY_WITHIN
                while (await client.get("/readyz")).status_code != 200:  # the workers warm up
                    assert time.monotonic() < give_up, "never ready"
                    await asyncio.sleep(0.05)
                return await asyncio.gather(*[client.post("/v1/plan", json=example("square_two_ur5")) for _ in range(3)])

    responses = asyncio.run(burst())
    statuses = sorted(r.status_code for r in responses)
    assert statuses[0] == 200 and 503 in statuses
    busy = next(r for r in responses if r.status_code == 503)
    assert busy.headers["retry-after"] == "1" and busy.headers["content-type"] == "application/problem+json"


def test_body_over_the_limit_is_a_413_declared_or_streamed():
    with client_for(max_body_bytes=600) as client:
        body = json.dumps(example("square_two_ur5"))
        assert len(body) > 600
        declared = client.post("/v1/plan", content=body, headers={"content-type": "application/json"})
        assert declared.status_code == 413 and declared.headers["content-type"] == "application/problem+json"
        streamed = client.post("/v1/plan", content=(chunk.encode() for chunk in [body[:500], body[500:]]),
                               headers={"content-type": "application/json"})
        assert streamed.status_code == 413


def test_step_and_path_limits_are_422_naming_the_field():
    with client_for(max_steps=1000) as client:
        long_screw = example("screw_nut_bolt")
        long_screw["tasks"][1]["turns"] = 50.0
        response = post_json(client, "/v1/plan", long_screw)
        assert response.status_code == 422 and response.json()["errors"][0]["loc"] == ["body", "timing", "sample_period"]
    with client_for(max_path_length=0.2) as client:
        far = example("square_two_ur5")
        far["tasks"][0]["waypoints"][1]["position"]["y"] = 0.5
        response = post_json(client, "/v1/plan", far)
        assert response.status_code == 422 and response.json()["errors"][0]["loc"] == ["body", "tasks", 0, "waypoints"]


class Capture(logging.Handler):
    def __init__(self):
        super().__init__()
        self.records: list[logging.LogRecord] = []

    def emit(self, record):
        self.records.append(record)


def test_request_id_is_echoed_or_assigned_and_logged(client):
    capture = Capture()
    logging.getLogger("tandem.access").addHandler(capture)
    try:
        echoed = client.get("/healthz", headers={"x-request-id": "cell-7-42"})
    finally:
        logging.getLogger("tandem.access").removeHandler(capture)
    assert echoed.headers["x-request-id"] == "cell-7-42"
    assert len(client.get("/healthz").headers["x-request-id"]) == 32
    record = capture.records[-1]
    assert record.fields["status"] == 200 and record.fields["path"] == "/healthz"


def test_json_log_line_carries_the_request_id():
    from service.observability import JsonFormatter, request_id

    token = request_id.set("abc")
    try:
        record = logging.LogRecord("tandem.access", logging.INFO, __file__, 1, "request", None, None)
        record.fields = {"status": 200}
        line = json.loads(JsonFormatter().format(record))
    finally:
        request_id.reset(token)
    assert line["request_id"] == "abc" and line["status"] == 200 and line["msg"] == "request"


def test_metrics_count_requests_and_plans(client):
    post_json(client, "/v1/plan", example("square_two_ur5"))
    text = client.get("/metrics").text
    assert 'tandem_requests_total{method="POST",route="/v1/plan",status="200"}' in text
    assert 'tandem_plan_seconds_count{mode="pinv"}' in text


def set_in(body: dict, path: list, value) -> dict:
    body = copy.deepcopy(body)
    target = body
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    return body


NUMERIC_FIELDS = [
    ["start", 0],
    ["workcell", "robots", 1, "base", "position", "x"],
    ["workcell", "robots", 1, "base", "orientation", "w"],
    ["workcell", "robots", 0, "link_radius"],
    ["tasks", 0, "waypoints", 2, "position", "y"],
    ["tasks", 0, "linear_speed"],
    ["timing", "sample_period"],
    ["timing", "velocity_scale"],
]


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("path", NUMERIC_FIELDS, ids=lambda p: ".".join(map(str, p)))
def test_non_finite_numbers_anywhere_are_422_naming_the_field(client, path, value):
    response = post_json(client, "/v1/plan", set_in(example("square_two_ur5"), path, value))
    assert response.status_code == 422
    assert any(e["loc"][1 : 1 + len(path)] == path for e in response.json()["errors"]), response.json()["errors"]


BAD = {
    "wrong joint count": (["start"], [0.0] * 13, 422),
    "zero quaternion": (["tasks", 0, "waypoints", 0, "orientation"], {"x": 0, "y": 0, "z": 0, "w": 0}, 422),
    "unknown catalog link": (["workcell", "robots", 0, "description"], {"urdf": {"xml": "<robot name='r'><link name='a'/></robot>", "base_link": "a", "tip_link": "b"}}, 422),
    "malformed URDF": (["workcell", "robots", 0, "description"], {"urdf": {"xml": "<robot", "base_link": "a", "tip_link": "b"}}, 422),
    "empty task list": (["tasks"], [], 422),
    "unknown field": (["secondary", "obstacle_avoidence"], True, 422),
    "unreachable target": (["tasks"], [{"type": "approach", "target": {"position": {"z": 5.0}}}], 200),
    "singular start": (["start"], [0.0] * 12, 200),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_matrix_never_gives_a_500(client, case):
    path, value, status = BAD[case]
    response = post_json(client, "/v1/plan", set_in(example("square_two_ur5"), path, value))
    assert response.status_code == status, response.text
    if status == 422:
        assert response.headers["content-type"] == "application/problem+json" and response.json()["errors"]
    if case == "unreachable target":
        assert response.json()["status"] == "failed"


def test_answers_written_in_slices_are_the_models_json(monkeypatch):
    """service.work writes points in slices (the deadline checked between them): the bytes
    read back as pydantic's own model_dump_json, ROS 2 message and comparison included."""
    import schemas
    from service import work
    from solver.errors import NO_DEADLINE
    from solver.plan import compare

    body = example("square_two_ur5")
    body["timing"] = {**body.get("timing", {}), "ros2": True}
    comparison = compare(schemas.PlanRequest.model_validate(body))
    assert len(comparison.pinv.points) > 7 and comparison.pinv.ros2_joint_trajectory is not None
    monkeypatch.setattr(work, "POINTS_PER_SLICE", 7)
    assert json.loads(work.comparison_json(comparison, NO_DEADLINE)) == json.loads(comparison.model_dump_json())
    comparison.hqp.ros2_joint_trajectory = None
    comparison.hqp.points = []
    assert json.loads(work.trajectory_json(comparison.hqp, NO_DEADLINE)) == json.loads(comparison.hqp.model_dump_json())
    from solver.errors import Deadline, DeadlineExceeded

    expired = Deadline(0.0)
    time.sleep(0.01)
    with pytest.raises(DeadlineExceeded):  # checked between slices: a huge answer stops at the deadline
        work.trajectory_json(comparison.pinv, expired)
