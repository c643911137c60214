"""Hostile input that used to reach a 500, on a live server: an STL with a vertex at NaN or
infinity (on /v1/plan and /v1/scene), a NUL byte in a /viewer/meshes/ path, and a CORS
preflight that is refused (problem+json) or that asks to DELETE a job (allowed), a request
with both Content-Length and Transfer-Encoding; and a start slower than any time limit."""

from __future__ import annotations

import base64
import math
import signal
import struct
import time

import httpx
import pytest

from live import READY_WITHIN, LiveServer
from planning import example

ORIGIN = "https://cell.example"


def _stl_with(vertex: tuple[float, float, float]) -> bytes:
    """A binary STL of a tetrahedron, one of whose vertices is `vertex`."""
    corners = [(0.0, 0.0, 0.0), (0.05, 0.0, 0.0), (0.0, 0.05, 0.0), vertex]
    faces = [(0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)]
    data = b"\0" * 80 + struct.pack("<I", len(faces))
    for face in faces:
        data += struct.pack("<3f", 0, 0, 0)
        data += b"".join(struct.pack("<3f", *corners[k]) for k in face) + b"\0\0"
    return data


@pytest.fixture(scope="module")
def live():
    with LiveServer(TANDEM_CORS_ORIGINS=ORIGIN) as server:
        yield server


def _problem(response: httpx.Response, status: int) -> dict:
    assert response.status_code == status, response.text[:400]
    assert response.headers["content-type"] == "application/problem+json"
    return response.json()


@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_a_mesh_vertex_that_is_not_finite_is_a_422_naming_the_part(live, value):
    body = example("square_two_ur5")
    mesh = {"type": "mesh", "data": base64.b64encode(_stl_with((0.0, 0.0, value))).decode()}
    body["workcell"]["robots"][0]["tool"]["geometry"] = [mesh]
    field = ["workcell", "robots", 0, "tool", "geometry", 0, "data"]
    for path, sent, under in (("/v1/plan", body, []), ("/v1/scene", {"request": body}, ["request"])):
        problem = _problem(httpx.post(live.url + path, json=sent, timeout=60), 422)
        assert problem["errors"][0]["loc"] == ["body", *under, *field], problem
        assert "finite" in problem["errors"][0]["msg"], problem


def test_a_nul_byte_in_a_mesh_path_is_a_404(live):
    for path in ("/viewer/meshes/a%00b.stl", "/viewer/meshes/ur_description/%00"):
        problem = _problem(httpx.get(live.url + path, timeout=10), 404)
        assert problem["type"] == "/problems/not-found", problem
    assert "Traceback" not in live.output()


def test_a_browser_may_cancel_a_job_and_a_refused_preflight_is_a_problem(live):
    def preflight(method: str, origin: str = ORIGIN) -> httpx.Response:
        headers = {"origin": origin, "access-control-request-method": method}
        return httpx.options(live.url + "/v1/jobs/" + "0" * 32, headers=headers, timeout=10)

    allowed = preflight("DELETE")
    assert allowed.status_code == 200, allowed.text
    assert "DELETE" in allowed.headers["access-control-allow-methods"]
    for refused, what in ((preflight("PUT"), "method"), (preflight("GET", "https://x.example"), "origin")):
        problem = _problem(refused, 400)
        assert what in problem["detail"], problem


def test_a_request_with_both_content_length_and_transfer_encoding_closes_its_connection(live):
    """Framed by its chunks, answered, then the connection closes: the bytes after it are never
    answered as a second request (RFC 9112, 6.1; a proxy in front that framed it by its
    Content-Length would have passed them on as the smuggled request)."""
    import socket

    host, port = live.url.removeprefix("http://").split(":")
    smuggled = b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n"
    request = (
        b"POST /v1/plan HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
        b"Content-Length: 7\r\nTransfer-Encoding: chunked\r\n\r\n2\r\n{}\r\n0\r\n\r\n" + smuggled
    )
    with socket.create_connection((host, int(port)), timeout=30) as connection:
        connection.sendall(request)
        received = b""
        while chunk := connection.recv(65536):  # until the server closes the connection
            received += chunk
    assert received.startswith(b"HTTP/1.1 422 "), received[:300]
    assert b"connection: close" in received.lower()
    assert received.count(b"HTTP/1.1 ") == 1, received


def test_a_slow_start_serves_503_not_ready_until_warm_and_then_plans(tmp_path):
    """However long the workers take to start (a busy machine), the server answers at once:
    /healthz 200, /readyz and the routes that need a worker 503 not-ready with Retry-After;
    then ready, and it plans. The start is held here (TANDEM_TEST_HOLD_START) past the old
    120 s start limit's share of a test: the hold ends when the test says so."""
    hold = tmp_path / "hold"
    hold.write_text("")
    with LiveServer(ready_path="/healthz", TANDEM_TEST_HOLD_START=str(hold)) as live:
        not_ready = _problem(httpx.get(live.url + "/readyz", timeout=10), 503)
        assert not_ready["type"] == "/problems/not-ready"
        refused = httpx.post(live.url + "/v1/plan", json=example("square_two_ur5"), timeout=10)
        assert _problem(refused, 503)["type"] == "/problems/not-ready"
        assert refused.headers["retry-after"] == "1"
        hold.unlink()
        give_up = time.monotonic() + READY_WITHIN
        while httpx.get(live.url + "/readyz", timeout=10).status_code != 200:
            assert time.monotonic() < give_up, "never ready"
            time.sleep(0.1)
        planned = httpx.post(live.url + "/v1/plan", json=example("square_two_ur5"), timeout=60)
        assert planned.status_code == 200 and planned.json()["status"] == "succeeded"
        assert "Traceback" not in live.output()


def test_a_server_stopped_while_it_starts_exits_promptly(tmp_path):
    """SIGTERM while the workers still start: a graceful exit (uvicorn re-raises the signal
    it handled), not the kill that LiveServer.stop sends after 15 s."""
    hold = tmp_path / "hold"
    hold.write_text("")
    with LiveServer(ready_path="/healthz", TANDEM_TEST_HOLD_START=str(hold)) as live:
        assert live.stop() == -signal.SIGTERM, live.output()[-2000:]
        assert "Traceback" not in live.output(), live.output()[-3000:]


# A tetrahedron in COLLADA, with a texture image that points elsewhere.
TRACKED_DAE = b"""<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit name="meter" meter="1"/><up_axis>Z_UP</up_axis></asset>
  <library_images><image id="skin"><init_from>http://tracker.example/skin.png</init_from></image></library_images>
  <library_geometries><geometry id="tetra"><mesh>
    <source id="p"><float_array id="pa" count="12">0 0 0 0.05 0 0 0 0.05 0 0 0 0.05</float_array>
      <technique_common><accessor source="#pa" count="4" stride="3"><param name="X" type="float"/>
        <param name="Y" type="float"/><param name="Z" type="float"/></accessor></technique_common></source>
    <vertices id="v"><input semantic="POSITION" source="#p"/></vertices>
    <triangles count="4"><input semantic="VERTEX" source="#v" offset="0"/><p>0 2 1 0 1 3 0 3 2 1 2 3</p></triangles>
  </mesh></geometry></library_geometries>
  <library_visual_scenes><visual_scene id="s"><node id="n"><instance_geometry url="#tetra"/></node></visual_scene>
  </library_visual_scenes>
  <scene><instance_visual_scene url="#s"/></scene>
</COLLADA>"""


def test_a_dae_meshs_external_image_urls_never_reach_the_viewer(live):
    from test_geometry import FOREARM, _inline_ur5_request

    request = _inline_ur5_request()
    urdf = request["workcell"]["robots"][1]["description"]["urdf"]
    dae = FOREARM.replace(".stl", ".dae")
    urdf["xml"] = urdf["xml"].replace(FOREARM, dae)
    del urdf["meshes"][FOREARM]
    urdf["meshes"][dae] = base64.b64encode(TRACKED_DAE).decode()
    scene = httpx.post(live.url + "/v1/scene", json={"request": request}, timeout=60)
    assert scene.status_code == 200, scene.text[:500]
    mesh = scene.json()["robots"][1]["meshes"][dae]
    assert mesh["format"] == "dae" and mesh["url"].startswith("data:application/octet-stream;base64,")
    drawn = base64.b64decode(mesh["url"].partition(",")[2])
    assert b"tracker.example" not in drawn and b"<image" not in drawn
    assert b"<library_geometries>" in drawn and b"ns0:" not in drawn  # the shape, unprefixed


def test_overload_is_refused_before_the_body_is_validated():
    """One planning place, taken by a long plan: the next request is a 503 queue-full at once,
    without its body being checked (a bad body still gets the 503, not its 422), and once the
    place is free the bad body gets its 422."""
    import concurrent.futures

    from planning import SLOW, long_plan

    bad = {**example("square_two_ur5"), "start": [0.0]}
    with LiveServer(TANDEM_PLAN_THREADS="1", TANDEM_QUEUE_SIZE="0", **SLOW) as live:
        with concurrent.futures.ThreadPoolExecutor(1) as pool:
            running = pool.submit(httpx.post, live.url + "/v1/plan", json=long_plan(), timeout=120)
            live.wait_for_work("plan")
            refused = httpx.post(live.url + "/v1/plan", json=bad, timeout=30)
            assert _problem(refused, 503)["type"] == "/problems/queue-full", refused.text
            assert refused.headers["retry-after"] == "1"
            assert running.result().status_code == 200
        assert _problem(httpx.post(live.url + "/v1/plan", json=bad, timeout=30), 422)["errors"]
