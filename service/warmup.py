"""Before reporting ready: build every catalog model, evaluate one workcell, plan short
tasks of every type in both modes with every secondary criterion, and take the singular
fallback once, so the compiled step kernels (numba, beside the tasks, the limits and the
HQP) are loaded, or compiled once into NUMBA_CACHE_DIR, before a request waits on them: a
request that compiled one would stall on it, and fail where the cache is read-only (the
image). tests/test_warmup.py holds that true.

`python -m service.warmup` (what make runs after an install) prints a line per phase and per
kernel compiled, with its time: a first install compiles them all, a warm cache none. It then
records the kernel signatures it loaded, beside numba's cache: a start whose solver sources
are those of the record loads exactly those from the cache (load_recorded_kernels, under a
second) instead of planning the warm-up plans again (about 4 s here)."""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import os
import pickle
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numba
from numba.core.event import Listener, install_listener
from numba.core.registry import CPUDispatcher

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


Report = Callable[[str], None]


def _quiet(line: str) -> None:
    pass


class _CompileReporter(Listener):
    """A numba compile listener: one report per kernel compiled (a cache miss), with its
    time; kernels compiled inside another's compile count in the outer one."""

    def __init__(self, report: Report):
        self.report, self.depth, self.started, self.count = report, 0, 0.0, 0

    def on_start(self, event) -> None:
        self.depth += 1
        if self.depth == 1:
            self.started = time.monotonic()

    def on_end(self, event) -> None:
        self.depth -= 1
        if self.depth == 0:
            self.count += 1
            kernel = event.data["dispatcher"].py_func
            seconds = time.monotonic() - self.started
            self.report(f"  compiled {kernel.__module__}.{kernel.__qualname__} in {seconds:.1f} s")


@contextlib.contextmanager
def _phase(report: Report, name: str) -> Iterator[None]:
    report(f"warm-up: {name}")
    started = time.monotonic()
    yield
    report(f"warm-up: {name}: {time.monotonic() - started:.1f} s")


def warm_up(report: Report = _quiet) -> None:
    if "plan" in _WARMED:  # a worker forked from the warm fork server (service.preload)
        return
    reporter = _CompileReporter(report)
    with install_listener("numba:compile", reporter):
        _warm_everything(report)
    report(f"warm-up: {reporter.count} kernels compiled (0: all from numba's cache)")
    _WARMED.add("plan")


def _warm_everything(report: Report) -> None:
    import numpy as np

    from schemas.scene import SceneRequest
    from solver.linalg import damped_pseudo_inverse
    from solver.plan import plan  # the planner's imports: only the planning workers need them
    from solver.scene import build_scene

    with _phase(report, "catalog models and one workcell's kinematics"):
        warm_kinematics()
    requests = _warm_plans()
    for k, request in enumerate(requests, 1):
        solver = f", {request.solver}" if request.mode == "hqp" else ""
        criteria = "every criterion" if request.secondary.posture else "default criteria"
        with _phase(report, f"plan {k}/{len(requests)} ({request.mode}{solver}, {criteria})"):
            trajectory = plan(request)
    with _phase(report, "the viewer's scene and the singular fallback"):
        body = {  # the viewer's scene of the last plan: its closest approaches, of every kind
            "request": request.model_dump(mode="json"),
            "trajectory": trajectory.model_dump(mode="json"),
        }
        build_scene(SceneRequest.model_validate(body))
        damped_pseudo_inverse(np.zeros((6, 12)))  # an SVD, which regular plans rarely reach


_SOLVER = Path(__file__).resolve().parent.parent / "solver"
KernelRecord = list[tuple[str, str, list[tuple]]]  # (module, kernel, signatures) per kernel


def record_path() -> Path:
    """Beside numba's cache: NUMBA_CACHE_DIR, else the solver's __pycache__ (numba's default),
    one file per Python and numba version."""
    cache = numba.config.CACHE_DIR  # type: ignore[attr-defined]  # set from the environment
    directory = Path(cache) if cache else _SOLVER / "__pycache__"
    versions = f"{sys.implementation.cache_tag}.numba-{numba.__version__}"
    return directory / f"tandem-kernels.{versions}.pickle"


def _solver_fingerprint() -> str:
    """The solver's sources: a record is used only for the sources it was made from."""
    digest = hashlib.sha256()
    for source in sorted(_SOLVER.rglob("*.py")):
        digest.update(str(source.relative_to(_SOLVER)).encode() + b"\0" + source.read_bytes())
    return digest.hexdigest()


def loaded_kernels() -> KernelRecord:
    """Every solver kernel this process has loaded or compiled, with its signatures."""
    kernels = []
    for name, module in list(sys.modules.items()):
        if name == "solver" or name.startswith("solver."):
            for attribute, value in vars(module).items():
                if isinstance(value, CPUDispatcher) and value.__module__ == name:
                    if value.overloads:
                        kernels.append((name, attribute, list(value.overloads)))
    return kernels


def record_kernels() -> Path:
    path = record_path()
    record = {"solver": _solver_fingerprint(), "kernels": loaded_kernels()}
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f"{path.name}.{os.getpid()}.tmp")  # one per writer
    temporary.write_bytes(pickle.dumps(record))
    temporary.replace(path)
    return path


def load_recorded_kernels(report: Report = _quiet) -> bool:
    """Load the recorded kernels from numba's cache; False (nothing done) without a record of
    these sources. A kernel missing from the cache is compiled, as the warm-up would."""
    try:
        record = pickle.loads(record_path().read_bytes())
        if record["solver"] != _solver_fingerprint():
            return False
        kernels = [
            (getattr(importlib.import_module(module), name), signatures)
            for module, name, signatures in record["kernels"]
        ]
    except Exception:  # no record, another numba's or a kernel renamed since: warm up instead
        return False
    import solver.plan  # noqa: F401  # the planner's imports, as the warm-up has them

    reporter = _CompileReporter(report)
    with install_listener("numba:compile", reporter):
        for kernel, signatures in kernels:
            for signature in signatures:
                kernel.compile(signature)
    report(f"warm-up: {len(kernels)} recorded kernels loaded, {reporter.count} compiled")
    _WARMED.add("plan")
    return True


def warm_start() -> None:
    """The fork server's warm-up: the recorded kernels, else the warm-up plans (and a record
    of them where the cache is writable)."""
    if load_recorded_kernels():
        warm_kinematics()  # the catalog's models, built once for every worker
        return
    warm_up()
    with contextlib.suppress(OSError):
        record_kernels()


def main() -> None:
    started = time.monotonic()
    warm_up(lambda line: print(line, file=sys.stderr, flush=True))
    print(f"warm-up: done in {time.monotonic() - started:.1f} s", file=sys.stderr, flush=True)
    print(f"warm-up: kernels recorded in {record_kernels()}", file=sys.stderr, flush=True)


if __name__ == "__main__":
    main()
