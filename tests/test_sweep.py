"""tandem-sweep on local Ray: rows equal to the direct plan() of each variant's request, a
worker killed mid-sweep, --resume after a killed run, and the spec's refusals."""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import os
import pty
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

import schemas
from service.settings import Settings
from service.sweep.results import Results, ResultsError
from service.sweep.spec import SpecError, assign, check_spec, load_spec
from solver.errors import Deadline
from solver.plan import plan
from tests.planning import LONG_PLAN_STEPS, example, long_plan

ROOT = Path(__file__).resolve().parents[1]
LIMITS = Settings().plan_limits()
X = "workcell.robots.1.base.position.x"
YAW = "workcell.robots.right.base.orientation.yaw"
COMPARED = (
    "status",
    "failure_kind",
    "reason",
    "duration",
    "max_position_error",
    "max_orientation_error",
    "min_obstacle_distance",
    "min_arm_distance",
    "min_self_distance",
    "max_joint_limit_violation",
)


def square_spec(xs=(0.9, 1.1), yaws=(math.pi - 0.3, math.pi, math.pi + 0.3), modes=("pinv", "hqp")):
    """2 x 3 x 2 variants of the square: robot 2's base x and yaw, both modes."""
    return {
        "request": example("square_two_ur5"),
        "vary": [{"path": X, "values": list(xs)}, {"path": YAW, "values": list(yaws)}],
        "modes": list(modes),
    }


def write_spec(tmp_path: Path, spec: dict) -> Path:
    path = tmp_path / "spec.json"
    path.write_text(json.dumps(spec))
    return path


@pytest.fixture(scope="module")
def local_ray():
    import ray

    from service.sweep.engine import start_ray

    concurrency = start_ray(None, 2)
    yield concurrency
    ray.shutdown()


def _expected_request(x: float, yaw: float, mode: str) -> dict:
    """The variant's request written out by hand: base x, and the base turned about z by yaw."""
    body = copy.deepcopy(example("square_two_ur5"))
    base = body["workcell"]["robots"][1]["base"]
    base["position"]["x"] = x
    base["orientation"] = {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}
    body["mode"] = mode
    return body


def test_rows_equal_the_direct_plan_of_each_variant(tmp_path, local_ray):
    from service.sweep.engine import run_variants

    sweep = load_spec(write_spec(tmp_path, square_spec()), LIMITS)
    results = Results(tmp_path / "out.parquet", sweep, resume=False, batch=5)
    run = run_variants(results, LIMITS, Settings().deadline, local_ray)
    table = results.finish()
    rows = table.to_pylist()
    assert run.planned == 12 and len(rows) == 12
    assert [row["variant"] for row in rows] == list(range(12))
    # (how Ray spread the variants over its workers is its scheduler's business)
    workers = {int(row["worker"].rsplit(":", 1)[1]) for row in rows}
    # at the service's own priority: Ray's default nice 15 starves them beside busy work
    assert {os.getpriority(os.PRIO_PROCESS, pid) for pid in workers} == {0}
    for row in rows:
        request = schemas.PlanRequest.model_validate(
            _expected_request(row[X], row[YAW], row["mode"])
        )
        direct = plan(request, Deadline(Settings().deadline), LIMITS)
        metrics = direct.metrics
        expected = {
            "status": direct.status,
            "failure_kind": direct.failure.kind if direct.failure else None,
            "reason": direct.reason,
            **{name: getattr(metrics, name) for name in COMPARED[3:]},
        }
        assert {name: row[name] for name in COMPARED} == expected, row["variant"]
        assert row["max_path_deviation"] == metrics.max_path_deviation.position
        assert row["max_path_deviation_orientation"] == metrics.max_path_deviation.orientation
        assert row["compute_time"] > 0 and row["worker_time"] >= row["compute_time"]
    assert {row["status"] for row in rows} == {"succeeded"}


def test_a_worker_killed_mid_sweep_loses_no_variant(tmp_path, local_ray):
    from service.sweep.engine import run_variants

    # 24 variants: after the first row, enough are left that the killed worker is planning
    # one, however fast the machine
    sweep = load_spec(write_spec(tmp_path, square_spec(xs=(0.9, 0.95, 1.05, 1.1))), LIMITS)
    results = Results(tmp_path / "out.parquet", sweep, resume=False)
    killed: list[int] = []
    busy: list[bool] = []

    def cpu_ticks(pid: int) -> int:
        utime, stime = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[11:13]
        return int(utime) + int(stime)

    def kill_soon(pid: int) -> None:
        """Kill the worker once it is planning its next variant (burning CPU: an idle Ray
        worker takes a tick now and then, a planning one most of them)."""
        give_up = time.monotonic() + 10
        while time.monotonic() < give_up:
            before = cpu_ticks(pid)
            time.sleep(0.2)
            if cpu_ticks(pid) - before >= 3:  # of 20 in 0.2 s (the other tests share the cores)
                busy.append(True)
                break
        os.kill(pid, signal.SIGKILL)
        killed.append(pid)

    def on_row(variant, row):
        if len(results.done) == 1:
            pid = int(row["worker"].rsplit(":", 1)[1])
            threading.Thread(target=kill_soon, args=(pid,)).start()

    run = run_variants(results, LIMITS, Settings().deadline, local_ray, on_row=on_row)
    rows = results.finish().to_pylist()
    assert killed == [killed[0]] and busy == [True], "no planning worker was killed"
    # What a sweep promises: every variant planned once, none lost with the killed worker's
    # (which worker took over is the scheduler's choice).
    assert run.planned == 24 and sorted(row["variant"] for row in rows) == list(range(24))
    assert {row["status"] for row in rows} == {"succeeded"}


def test_a_variant_with_no_answer_is_stopped_and_stored_as_a_timeout(tmp_path, local_ray):
    """The backstop past the deadlines (a plan that never checked its deadline): here a
    plan of 8.6 s at least (its size, paused at each step) against 0.05 s."""
    from service.sweep.engine import run_variants

    slow = dataclasses.replace(LIMITS, step_pause=0.002)  # at least 8.6 s on any machine
    spec = {"request": long_plan(), "vary": [{"path": "timing.sample_period", "values": [0.003]}]}
    sweep = load_spec(write_spec(tmp_path, spec), slow)
    results = Results(tmp_path / "out.parquet", sweep, resume=False)
    started = time.monotonic()
    run = run_variants(results, slow, Settings().deadline, local_ray, hung_after=0.05)
    (row,) = results.finish().to_pylist()
    assert time.monotonic() - started < LONG_PLAN_STEPS * slow.step_pause  # stopped, not waited for
    assert run.statuses == {"timeout": 1} and row["status"] == "timeout"
    assert row["failure_kind"] == "deadline" and "its worker was stopped" in row["reason"]


def _read_all(descriptor: int, into: list[bytes]) -> None:
    while True:
        try:
            chunk = os.read(descriptor, 4096)
        except OSError:  # the other end closed
            return
        if not chunk:
            return
        into.append(chunk)


def _parts(output: Path) -> list[Path]:
    parts = output.with_name(output.name + ".parts")
    return sorted(parts.glob("*.parquet")) if parts.is_dir() else []


def test_resume_after_a_killed_run_plans_only_the_missing_variants(
    tmp_path, local_ray, capsys
):
    """The first run (its own process, its own Ray) killed once 4 batches are stored; the
    resumed run (in this process, on the test's Ray) plans the rest and keeps those."""
    from service.sweep.cli import main

    spec = write_spec(tmp_path, square_spec())
    output = tmp_path / "out.parquet"
    arguments = [str(spec), "-o", str(output)]
    leader, follower = pty.openpty()  # on a terminal, the progress bar shows
    first = subprocess.Popen(
        [sys.executable, "-m", "service.sweep.cli", *arguments, "--workers", "1", "--batch", "1"],
        stderr=follower,
        start_new_session=True,
    )
    os.close(follower)
    shown: list[bytes] = []
    reader = threading.Thread(target=_read_all, args=(leader, shown))
    reader.start()
    give_up = time.monotonic() + 180
    while len(_parts(output)) < 4 and first.poll() is None and time.monotonic() < give_up:
        time.sleep(0.05)
    os.killpg(first.pid, signal.SIGKILL)  # the driver and the Ray it started
    first.wait()
    reader.join(timeout=10)
    os.close(leader)
    bar = b"".join(shown).decode(errors="replace")
    assert "/12 [" in bar and "succeeded=" in bar, bar[-2000:]
    stored = {
        row["variant"]: row for part in _parts(output) for row in pq.read_table(part).to_pylist()
    }
    assert 4 <= len(stored) < 12 and not output.exists()
    assert main([*arguments, "--resume"]) == 0
    printed = capsys.readouterr().err
    assert f"planned {12 - len(stored)} (" in printed and f"{len(stored)} already stored" in printed
    rows = pq.read_table(output).to_pylist()
    assert [row["variant"] for row in rows] == list(range(12))
    assert not _parts(output)
    first_run = next(iter(stored.values()))["run"]
    for row in rows:
        if row["variant"] in stored:
            assert row == stored[row["variant"]]  # kept, not planned again
        else:
            assert row["run"] != first_run
    assert len({row["run"] for row in rows}) == 2
    figure = tmp_path / "map.png"
    again = subprocess.run(
        [sys.executable, "-m", "service.sweep.cli", *arguments, "--resume", "--map", str(figure)],
        capture_output=True, text=True, timeout=300,
    )
    assert again.returncode == 0 and "planned 0 (none), 12 already stored" in again.stderr
    assert "Ray" not in again.stderr  # nothing missing: Ray is not started
    from PIL import Image

    assert Image.open(figure).size[0] > 800  # the map, two panels, redrawn from the results


def test_an_orientation_angle_sets_that_angle_and_keeps_the_others():
    document = {"orientation": {"x": 0, "y": 0, "z": 1, "w": 0}}  # yaw pi
    assign(document, "orientation.yaw", math.pi / 2)
    assert np.allclose(
        [document["orientation"][k] for k in "xyzw"], [0, 0, math.sqrt(0.5), math.sqrt(0.5)]
    )
    roll, yaw = 0.3, 1.0
    document = {"orientation": {"x": math.sin(roll / 2), "y": 0, "z": 0, "w": math.cos(roll / 2)}}
    assign(document, "orientation.yaw", yaw)
    x, y, z, w = (document["orientation"][k] for k in "xyzw")
    rotation = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    c, s = math.cos, math.sin
    rz = np.array([[c(yaw), -s(yaw), 0], [s(yaw), c(yaw), 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, c(roll), -s(roll)], [0, s(roll), c(roll)]])
    assert np.allclose(rotation, rz @ rx)


def _refusal(spec: dict) -> str:
    with pytest.raises(SpecError) as error:
        check_spec(schemas_sweep(spec), LIMITS, max_variants=1000)
    return str(error.value)


def schemas_sweep(spec: dict):
    from schemas.sweep import SweepSpec

    return SweepSpec.model_validate_json(json.dumps(spec))


@pytest.mark.parametrize(
    ("vary", "named"),
    [
        ([{"path": "workcell.robots.1.base.positon.x", "values": [1.0]}],
         "vary[0] (workcell.robots.1.base.positon.x = 1.0): the request is invalid at "
         "workcell.robots.1.base.positon: Extra inputs are not permitted"),
        ([{"path": "workcell.robots.5.base.position.x", "values": [1.0]}],
         "vary[0].path 'workcell.robots.5.base.position.x': index 5 is past the list's 2 items"),
        ([{"path": "workcell.robots.middle.base.position.x", "values": [1.0]}],
         "'middle' is not an index and names no item of the list"),
        ([{"path": X, "values": [1.0, "far"]}],
         f'vary[0] ({X} = "far"): the request is invalid at {X}: Input should be a valid number'),
        ([{"path": X, "values": [1.0, 2000.0]}], f"vary[0] ({X} = 2000.0)"),
        ([{"path": YAW, "values": [True]}], "an angle is a finite number of radians, not True"),
        ([{"path": "start.0.x", "values": [1.0]}], "'x' is inside a float, not an object"),
        ([{"path": "mode", "values": ["hqp"]}], "vary[0].path: 'mode' is varied by modes"),
        ([{"path": X, "values": [1.0]}, {"path": X, "values": [1.1]}],
         f"vary[1].path: '{X}' is varied twice"),
        ([{"path": X, "values": [1.0, 1.0]}], f"vary[0] ({X}): the value 1.0 is given twice"),
        ([{"path": X, "range": [0.5, 1.5, 40]}, {"path": YAW, "range": [0, 1, 20]}],
         "vary: 40 x 20 values x 2 modes = 1600 variants, over the 1000 a sweep may plan"),
        ([{"path": "workcell..x", "values": [1.0]}], "an empty key"),
    ],
)
def test_bad_specs_are_refused_naming_the_field_and_value(vary, named):
    spec = square_spec()
    spec["vary"] = vary
    assert named in _refusal(spec)


def test_the_base_request_and_the_spec_fields_are_checked(tmp_path):
    spec = square_spec()
    spec["request"]["start"] = spec["request"]["start"][:5]
    assert _refusal(spec).startswith("request: start:")
    spec = square_spec()
    spec["request"]["tasks"][0]["linear_speed"] = -1
    assert _refusal(spec).startswith("request: invalid at tasks.0.move.linear_speed")
    for vary, named in [
        ([{"path": X, "values": [1.0], "range": [0, 1, 2]}], "vary.0: Value error, give either"),
        ([{"path": X, "range": [0, 1, 0]}], "range's n must be 1..10000"),
        ([{"path": X}], "give either values or range"),
        ([], "vary: List should have at least 1 item"),
    ]:
        spec = square_spec()
        spec["vary"] = vary
        with pytest.raises(SpecError, match=named.replace("(", r"\(").replace("[", r"\[")):
            load_spec(write_spec(tmp_path, spec), LIMITS)
    with pytest.raises(SpecError, match="No such file"):
        load_spec(tmp_path / "missing.json", LIMITS)
    for text, named in [
        ('{"request": {}, ', "spec.json: Invalid JSON: EOF while parsing"),
        ('{"request": ' + "[" * 100_000 + "]" * 100_000 + "}", "recursion limit exceeded"),
    ]:
        (tmp_path / "spec.json").write_text(text)
        with pytest.raises(SpecError, match=named):
            load_spec(tmp_path / "spec.json", LIMITS)


def test_the_cli_refuses_before_starting_ray(tmp_path):
    spec = square_spec()
    spec["modes"] = ["both"]
    result = subprocess.run(
        [sys.executable, "-m", "service.sweep.cli", str(write_spec(tmp_path, spec)), "-o",
         str(tmp_path / "out.parquet")],
        capture_output=True, text=True, timeout=60,
    )
    assert result.returncode == 2
    assert "invalid sweep:" in result.stderr and "modes.0: Input should be 'pinv' or 'hqp'" in (
        result.stderr
    )
    assert "Ray" not in result.stderr


def test_an_existing_output_is_neither_overwritten_nor_resumed_for_another_spec(tmp_path):
    output = tmp_path / "out.parquet"
    sweep = load_spec(write_spec(tmp_path, square_spec()), LIMITS)
    results = Results(output, sweep, resume=False)
    results.finish()
    with pytest.raises(ResultsError, match="exists: --resume completes it"):
        Results(output, sweep, resume=False)
    other = load_spec(write_spec(tmp_path, square_spec(xs=(0.9, 1.2))), LIMITS)
    with pytest.raises(ResultsError, match="another spec's results"):
        Results(output, other, resume=True)
    assert Results(output, sweep, resume=True).missing() == list(sweep.variants())
