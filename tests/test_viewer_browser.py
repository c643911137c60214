"""The viewer (GET /viewer) in a real headless Chromium (Debian's, driven by Playwright),
against a live service: the page loads with no console errors, its canvas is not blank, both
arms are drawn, and at chosen times the joint values it applies equal the trajectory's
interpolation (scipy's quintic through each sample's position, velocity and acceleration)
while the tool frames it draws sit where pinocchio puts them.

Workcells: the square example planned from the page (catalog UR5 meshes); a URDF UR5 with
its meshes sent inline beside a DH Stanford arm (a prismatic joint; its URDF written by the
service); one model with two tips on a waist (capsules); and `tandem-plan --html`'s page
opened from disk. The synthetic trajectories carry random velocities and accelerations, so
a straight or cubic interpolation would fail the comparison."""

from __future__ import annotations

import base64
import io
import json
import math
import os
import shutil

import numpy as np
import pytest
import schemas
from PIL import Image
from playwright.sync_api import sync_playwright
from scipy.interpolate import BPoly

from conftest import STANFORD_DH, UR5_URDF, dh_description, erd_urdf, example_robot_data_dir
from live_server import live_server
from planning import example
from service.cli import main as tandem_plan
from solver.convert import workcell_from_schema
from urdf_samples import torso_two_ur5_urdf


CHROMIUM_FLAGS = [
    "--headless=new", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader", "--disable-background-networking", "--disable-component-update",
    "--disable-sync", "--no-first-run", "--disable-quic",
]


def chromium_path() -> str:
    """TANDEM_CHROMIUM, or a Chromium on PATH; a missing browser fails (never skips)."""
    candidates = [os.environ.get("TANDEM_CHROMIUM", "")] + [
        shutil.which(name) or "" for name in ("chromium", "chromium-browser", "google-chrome")
    ]
    for candidate in candidates:
        if candidate and os.access(candidate, os.X_OK):
            return candidate
    pytest.fail("no Chromium for the viewer's browser test: `make test` installs Debian's "
                "(apt-get install chromium) when run as root; otherwise install it, or set "
                "TANDEM_CHROMIUM=/path/to/chromium")


@pytest.fixture(scope="module")
def server():
    with live_server() as live:
        yield live


@pytest.fixture(scope="module")
def browser():
    with sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=chromium_path(), args=CHROMIUM_FLAGS)
        yield chromium
        chromium.close()


@pytest.fixture
def open_page(browser):
    """Page(url) for the test; every page it opened is closed after it (an open viewer keeps
    rendering, and would slow the tests after it)."""
    pages: list[Page] = []

    def opened(url: str) -> Page:
        pages.append(Page(browser, url))
        return pages[-1]

    yield opened
    for page in pages:
        page.page.close()


PAGE_LIMIT_MS = 300_000  # a generous bound on a condition, not a duration the test expects


class Page:
    """A viewer page with its console watched: errors, failed requests, uncaught throws."""

    def __init__(self, browser, url: str):
        self.page = browser.new_page(viewport={"width": 1200, "height": 800})
        self.errors: list[str] = []
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        self.page.on("pageerror", lambda e: self.errors.append(f"uncaught: {e}"))
        self.page.on("requestfailed", lambda r: self.errors.append(f"request failed: {r.url}"))
        # Readiness is the page's own condition (wait_ready), not its load event, which a
        # loaded 2-core machine delivered after Playwright's default 30 s for a 1.8 MB page.
        self.page.set_default_timeout(PAGE_LIMIT_MS)  # every action's auto-wait, too
        self.page.goto(url, wait_until="commit")
        self.page.wait_for_function("window.tandem !== undefined")  # the page's script ran

    def wait_ready(self):
        self.page.wait_for_function("window.tandem.ready || window.tandem.errors.length > 0")
        assert self.page.evaluate("window.tandem.errors") == []
        assert self.page.evaluate("window.tandem.ready")

    def state(self, time: float) -> dict:
        return self.page.evaluate("(t) => { const s = tandem.seek(t); return {time: s.time, "
                                  "joints: s.joints, tools: s.tools}; }", time)


def _reference(trajectory: dict, times: np.ndarray) -> np.ndarray:
    """scipy's piecewise quintic through every sample's (position, velocity, acceleration)."""
    points = trajectory["points"]
    t = np.array([p["time_from_start"] for p in points])
    q = np.array([p["positions"] for p in points])
    v = np.array([p["velocities"] for p in points])
    a = np.array([p["accelerations"] for p in points])
    out = np.empty((len(times), q.shape[1]))
    for j in range(q.shape[1]):
        spline = BPoly.from_derivatives(t, np.stack([q[:, j], v[:, j], a[:, j]], axis=1))
        out[:, j] = spline(times)
    return out


def _check_against_model(page: Page, request: dict, trajectory: dict, times) -> None:
    """The joint values applied at each time equal the reference interpolation, and the tool
    frames the page draws are pinocchio's forward kinematics of them."""
    workcell = workcell_from_schema(schemas.Workcell.model_validate(request["workcell"]))
    expected = _reference(trajectory, np.asarray(times))
    for time, q in zip(times, expected):
        state = page.state(float(time))
        applied = np.array([state["joints"][name] for name in trajectory["joint_names"]])
        np.testing.assert_allclose(applied, q, atol=1e-9, err_msg=f"joints at t={time}")
        for arm, T in enumerate(workcell.tool_poses(q)):
            np.testing.assert_allclose(state["tools"][arm], T.translation, atol=1e-6,
                                       err_msg=f"tool {arm + 1} at t={time}")


def _check_drawn(page: Page) -> None:
    """Both arms cover canvas pixels, and the canvas itself is not blank."""
    pixels = page.page.evaluate("tandem.drawnPixels()")
    assert len(pixels) >= 1 and min(pixels) > 500, pixels
    image = Image.open(io.BytesIO(page.page.locator("#view").screenshot())).convert("RGB")
    colors = np.asarray(image).reshape(-1, 3)
    background = np.array([0xF4, 0xF5, 0xF7])
    drawn = np.abs(colors.astype(int) - background).sum(axis=1) > 30
    assert drawn.mean() > 0.03, f"only {drawn.mean():.1%} of the canvas differs from the background"
    assert len(np.unique(colors, axis=0)) > 200  # shaded surfaces, not a flat fill


def _synthetic(workcell_dict: dict, rng, count: int = 6) -> dict:
    """A trajectory through random in-limit samples with random velocities and accelerations."""
    workcell = workcell_from_schema(schemas.Workcell.model_validate(workcell_dict))
    lower = np.where(np.isfinite(workcell.lower), workcell.lower, -math.pi)
    upper = np.where(np.isfinite(workcell.upper), workcell.upper, math.pi)
    centre, half = (lower + upper) / 2, (upper - lower) / 2
    times = np.cumsum(rng.uniform(0.2, 0.6, count)) - 0.2
    times[0] = 0.0
    points = [{
        "positions": (centre + 0.4 * half * rng.uniform(-1, 1, workcell.dof)).tolist(),
        "velocities": rng.uniform(-0.5, 0.5, workcell.dof).tolist(),
        "accelerations": rng.uniform(-2, 2, workcell.dof).tolist(),
        "time_from_start": float(t),
    } for t in times]
    return {"joint_names": workcell.joint_names, "points": points,
            "segments": [{"task": 0, "type": "move", "start_index": 0, "end_index": count - 1}]}


def _times(trajectory: dict, rng, count: int = 6) -> list[float]:
    end = trajectory["points"][-1]["time_from_start"]
    return [0.0, end, *rng.uniform(0.0, end, count)]


def _show(page: Page, request: dict, trajectory: dict) -> None:
    page.page.evaluate("([r, t]) => tandem.showFromService(r, t)", [request, trajectory])
    page.wait_ready()


def test_square_planned_from_the_page(server, open_page, rng):
    page = open_page(f"{server.url}/viewer")
    request = example("square_two_ur5")
    page.page.fill("#request", json.dumps(request))
    page.page.click("#plan")
    page.wait_ready()
    trajectory = json.loads(page.page.input_value("#trajectory"))
    assert trajectory["status"] == "succeeded"
    assert page.page.evaluate("tandem.robots.map(r => r.meshes)") == [7, 7]  # 7 UR5 meshes each
    _check_drawn(page)
    _check_against_model(page, request, trajectory, _times(trajectory, rng))
    # The timeline: the segment and the clock follow the time.
    page.state(trajectory["points"][-1]["time_from_start"] / 2)
    assert "move (task 0)" in page.page.text_content("#segment")
    assert page.errors == []


def test_a_stored_job_opened_by_its_id(server, open_page, rng):
    import httpx
    import time

    request = example("carry_box_two_ur5")
    job_id = httpx.post(f"{server.url}/v1/jobs", json=request, timeout=30).json()["id"]
    deadline = time.monotonic() + 60
    while (job := httpx.get(f"{server.url}/v1/jobs/{job_id}", timeout=10).json())["status"] in ("queued", "running"):
        assert time.monotonic() < deadline, job
        time.sleep(0.1)
    page = open_page(f"{server.url}/viewer?job={job_id}")
    page.wait_ready()
    assert json.loads(page.page.input_value("#request")) == request
    _check_drawn(page)
    _check_against_model(page, request, job["result"], _times(job["result"], rng))
    assert page.errors == []
    missing = open_page(f"{server.url}/viewer?job={'0' * 32}")
    missing.page.wait_for_function("window.tandem.errors.length > 0")
    assert "404" in " ".join(missing.page.evaluate("window.tandem.errors"))


def _inline_meshes(xml: str) -> dict[str, str]:
    """The URDF's collision meshes from example-robot-data, base64, by their URI."""
    robots = example_robot_data_dir()
    meshes = {}
    for uri in set(part.split('"')[0] for part in xml.split('filename="')[1:]):
        if "/collision/" in uri:
            path = robots / uri.removeprefix("package://example-robot-data/robots/")
            meshes[uri] = base64.b64encode(path.read_bytes()).decode()
    return meshes


def test_inline_meshes_beside_a_dh_arm_with_a_prismatic_joint(server, open_page, rng):
    xml = erd_urdf(UR5_URDF)
    ur5 = {"urdf": {"xml": xml, "base_link": "base_link", "tip_link": "tool0",
                    "meshes": _inline_meshes(xml)}}
    box = {"type": "box", "pose": {"position": {"z": 0.05}}, "size": {"x": 0.04, "y": 0.04, "z": 0.1}}
    workcell = {"robots": [
        {"name": "ur5", "description": ur5, "collision": "urdf",
         "tool": {"position": {"z": 0.1}, "geometry": [box]}},
        {"name": "stanford", "description": dh_description(STANFORD_DH, "standard"),
         "base": {"position": {"x": 1.0, "y": 0.2}, "orientation": {"z": 1.0, "w": 0.0}}},
    ], "obstacles": [{"type": "sphere", "center": {"x": 0.5, "y": 0.5, "z": 0.4}, "radius": 0.1}]}
    request = {"workcell": workcell, "tasks": [{"type": "approach", "target": {}}]}
    trajectory = _synthetic(workcell, rng)
    page = open_page(f"{server.url}/viewer")
    _show(page, request, trajectory)
    robots = page.page.evaluate("tandem.robots.map(r => [r.name, r.meshes])")
    assert robots[0] == ["ur5", 7] and robots[1][0] == "stanford" and robots[1][1] == 6
    _check_drawn(page)
    _check_against_model(page, request, trajectory, _times(trajectory, rng))
    assert page.errors == []


def test_one_model_with_two_tips_on_a_waist(server, open_page, rng):
    workcell = {"model": {
        "description": {"urdf": {"xml": torso_two_ur5_urdf(), "base_link": "base_link"}},
        "base": {"position": {"x": 0.5}}, "link_radius": 0.04,
        "arms": [{"name": "left", "tip_link": "left_tool0", "tool": {"position": {"z": 0.1}}},
                 {"name": "right", "tip_link": "right_tool0", "tool": {"position": {"z": 0.1}}}]}}
    request = {"workcell": workcell, "tasks": [{"type": "approach", "target": {}}]}
    trajectory = _synthetic(workcell, rng)
    assert trajectory["joint_names"][0] == "shared/waist"
    page = open_page(f"{server.url}/viewer")
    _show(page, request, trajectory)
    _check_against_model(page, request, trajectory, _times(trajectory, rng))
    assert page.errors == []


def test_the_cli_page_opens_from_disk(open_page, rng, tmp_path):
    request_file = tmp_path / "request.json"
    request_file.write_text(json.dumps(example("carry_box_two_ur5")))
    page_file = tmp_path / "carry.html"
    code = tandem_plan([str(request_file), "-o", str(tmp_path / "carry.json"), "--html", str(page_file)])
    assert code == 0
    trajectory = json.loads((tmp_path / "carry.json").read_text())
    page = open_page(page_file.as_uri())
    page.wait_ready()
    _check_drawn(page)
    _check_against_model(page, example("carry_box_two_ur5"), trajectory, _times(trajectory, rng))
    assert page.page.evaluate("tandem.scene.closest.map(c => c.kind)") == ["obstacle", "arm"]
    assert page.errors == []


def test_a_sweep_map_cell_opens_its_variant_in_the_viewer(server, browser, open_page, rng, tmp_path):
    """tandem-sweep --html: a cell's link carries its variant's request to /viewer, which
    plans and draws it."""
    from service.settings import Settings
    from service.sweep.figure import write_map_page
    from service.sweep.results import Results
    from service.sweep.spec import check_spec
    from service.sweep.variant import plan_variant
    from schemas.sweep import SweepSpec

    path = "workcell.robots.right.base.position.x"
    spec = {"request": example("square_two_ur5"), "vary": [{"path": path, "values": [0.9, 1.1]}],
            "modes": ["hqp"]}
    limits = Settings().plan_limits()
    sweep = check_spec(SweepSpec.model_validate_json(json.dumps(spec)), limits)
    results = Results(tmp_path / "map.parquet", sweep, resume=False)
    for variant in sweep.variants():
        row = plan_variant(sweep.spec.request, sweep.paths, variant.values, variant.mode, limits, 30)
        results.add(variant, row)
    write_map_page(results.finish(), sweep, tmp_path / "map.html", viewer=f"{server.url}/viewer")
    map_page = browser.new_page()
    map_page.goto((tmp_path / "map.html").as_uri())
    cells = map_page.locator("td a")
    assert cells.count() == 2
    href = cells.nth(1).get_attribute("href")
    map_page.close()
    page = open_page(href)
    page.wait_ready()
    expected = sweep.request(sweep.variant(1))
    assert json.loads(page.page.input_value("#request")) == expected
    assert expected["workcell"]["robots"][1]["base"]["position"]["x"] == 1.1
    trajectory = json.loads(page.page.input_value("#trajectory"))
    assert trajectory["status"] == "succeeded" and trajectory["mode"] == "hqp"
    _check_drawn(page)
    _check_against_model(page, expected, trajectory, _times(trajectory, rng))
    assert page.errors == []
