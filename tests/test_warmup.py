"""The warm-up (service.warmup) compiles every kernel signature the requests use, and a start
from its record loads them all: after it, the examples in every mode, backend and self-motion, with and without their secondary
criteria, a keep-speed move, every other example (meshes, parts, self-clearance, a carry) in
both modes and the two-tip waist model, and the viewer's scenes of them, compile nothing new. A compile at request time would stall
the request and, where numba's cache is read-only (the image), fail it."""

from __future__ import annotations

import subprocess
import sys

from live import ROOT

CODE = """
import sys
sys.path.insert(0, "tests")
import numba
from service.warmup import load_recorded_kernels
from planning import example, run

def signatures():
    found = {}
    for name, module in list(sys.modules.items()):
        if name.startswith("solver"):
            for value in vars(module).values():
                if isinstance(value, numba.core.registry.CPUDispatcher):
                    found[f"{value.__module__}.{value.__name__}"] = len(value.signatures)
    return found

assert load_recorded_kernels(), "no record of these sources"  # what a start does
before = signatures()
variants = [{"mode": "pinv"}, {"mode": "pinv", "secondary": {}}, {"mode": "hqp", "solver": "daqp"},
            {"mode": "hqp", "secondary": {}}, {"mode": "hqp", "solver": "osqp"}]
for name in ("square_two_ur5", "screw_nut_bolt", "reversal_then_mate"):
    for variant in variants:
        run({**example(name), **variant})
projected = example("square_two_ur5")
projected["secondary"]["self_motion"] = "projected"
run(projected)
for name in ("fixture_two_ur5", "nut_bolt_parts", "folded_arm_two_ur5", "carry_box_two_ur5"):
    for mode in ("pinv", "hqp"):
        run({**example(name), "mode": mode})
from test_shared_joints import _torso_screw
for mode in ("pinv", "hqp"):
    run(_torso_screw(mode))
keep_speed = example("square_two_ur5")
keep_speed["tasks"][0]["keep_speed"] = True
run(keep_speed)
import json
from schemas.scene import SceneRequest
from solver.scene import build_scene
for body in [example(name) for name in ("square_two_ur5", "carry_box_two_ur5", "folded_arm_two_ur5")] + [_torso_screw("pinv")]:
    trajectory = json.loads(run(body).model_dump_json())
    build_scene(SceneRequest.model_validate({"request": body, "trajectory": trajectory}))
after = signatures()
print({name: (before.get(name, 0), count) for name, count in after.items() if count != before.get(name, 0)})
"""


def test_after_a_start_from_the_warm_ups_record_no_request_compiles_a_kernel():
    """The warm-up's record (`python -m service.warmup`, as make runs it), loaded in a fresh
    process as a start loads it, holds every kernel the requests use."""
    subprocess.run([sys.executable, "-m", "service.warmup"], cwd=ROOT, capture_output=True,
                   check=True)
    out = subprocess.run([sys.executable, "-c", CODE], cwd=ROOT, capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip().splitlines()[-1] == "{}", out.stdout


def test_a_record_of_other_sources_or_of_a_kernel_gone_is_not_loaded(tmp_path, monkeypatch):
    """A start loads the record only for the sources it was made from; else (a source
    edited, a kernel renamed, no record) it plans the warm-up plans instead."""
    import pickle

    from service import warmup

    record = tmp_path / "record.pickle"
    monkeypatch.setattr(warmup, "record_path", lambda: record)
    monkeypatch.setattr(warmup, "_WARMED", set())  # this process's own, left as it was
    assert not warmup.load_recorded_kernels()  # none
    fingerprint = warmup._solver_fingerprint()
    kernel = ("solver.linalg", "_damped_by_svd", [])
    for solver, kernels in ((fingerprint[::-1], [kernel]), (fingerprint, [("solver.linalg", "gone", [])])):
        record.write_bytes(pickle.dumps({"solver": solver, "kernels": kernels}))
        assert not warmup.load_recorded_kernels()
    record.write_bytes(pickle.dumps({"solver": fingerprint, "kernels": [kernel]}))
    assert warmup.load_recorded_kernels()


def test_the_fingerprint_follows_every_solver_source(tmp_path, monkeypatch):
    from service import warmup

    for name in ("a.py", "resolve/b.py"):
        (tmp_path / name).parent.mkdir(exist_ok=True)
        (tmp_path / name).write_text("x = 1\n")
    monkeypatch.setattr(warmup, "_SOLVER", tmp_path)
    before = warmup._solver_fingerprint()
    (tmp_path / "resolve/b.py").write_text("x = 2\n")
    assert warmup._solver_fingerprint() != before


def test_the_warm_up_reports_each_kernel_it_compiles_once():
    """`python -m service.warmup` prints a line per kernel compiled: one for a kernel and the
    kernel it calls (compiled inside it), none for a signature already compiled."""
    import numba
    from numba.core.event import install_listener

    from service.warmup import _CompileReporter

    @numba.njit
    def inner(x):
        return x + 1.0

    @numba.njit
    def outer(x):
        return inner(x) * 2.0

    lines: list[str] = []
    reporter = _CompileReporter(lines.append)
    with install_listener("numba:compile", reporter):
        outer(1.0)
        outer(2.0)
    assert outer(1.0) == 4.0
    assert reporter.count == 1 and len(lines) == 1, lines
    assert "outer" in lines[0] and lines[0].endswith(" s"), lines
