"""The code's shape (issue 12): no function in solver/ or service/ over 60 lines, counted by
the syntax tree (decorators excluded, docstring and body included)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MAX_LINES = 60


def test_no_function_in_solver_or_service_is_over_60_lines():
    long = []
    for package in ("solver", "service"):
        for file in sorted((ROOT / package).rglob("*.py")):
            for node in ast.walk(ast.parse(file.read_text())):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    lines = node.end_lineno - node.lineno + 1
                    if lines > MAX_LINES:
                        long.append(f"{file.relative_to(ROOT)}:{node.lineno} {node.name} ({lines} lines)")
    assert not long, "\n".join(long)


def test_nothing_at_run_time_imports_toppra():
    """toppra ships Linux x86-64 wheels only: the service and a whole plan run without it (it
    is the test oracle of solver/topp.py)."""
    import subprocess
    import sys

    code = ("import json, sys, schemas, service.app, service.work\n"
            "from solver.plan import plan\n"
            "body = json.load(open('examples/square_two_ur5.json'))\n"
            "assert plan(schemas.PlanRequest.model_validate(body)).status == 'succeeded'\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('toppra', 'matplotlib')))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout


def test_the_server_and_its_checking_workers_import_no_planner():
    """Start-up (the first plan within 3 s): the server process imports no solver model at all
    (neither pinocchio, coal, numpy nor numba: /v1/robots is a kinematics worker's); the
    kinematics and check workers (service.work, warmed by warm_kinematics) not the planner,
    its timing (scipy.interpolate) or the QP solvers."""
    import subprocess
    import sys

    heavy = ("solver.plan", "solver.timing", "solver.planner", "scipy.interpolate", "qpsolvers")
    code = ("import sys, service.__main__, service.app\n"
            "print(sorted(m for m in sys.modules if m in ('solver.jacobians', 'numba', 'pinocchio', 'coal', 'numpy')))\n"
            "import service.work\n"
            "from service.warmup import warm_kinematics\n"
            "warm_kinematics()\n"
            f"print(sorted(m for m in sys.modules if m in {heavy!r}))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.split("\n")[:2] == ["[]", "[]"], out.stdout


def test_the_workers_import_no_web_framework():
    """A worker's imports are on a start's path to its first plan: the fork server's modules
    (service.work, service.warmup) import neither FastAPI, Starlette nor uvicorn, and nor does
    a job as the server sends it (a RawBody that imported FastAPI cost each worker's first
    job 0.5 s)."""
    import pickle
    import subprocess
    import sys

    from service.settings import Settings
    from service.validation import RawBody

    job = pickle.dumps(("check_plan", None, None, (RawBody(b"{}"), Settings().plan_limits())))
    code = ("import pickle, sys, service.work, service.warmup, solver.plan\n"
            "pickle.loads(sys.stdin.buffer.read())\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('fastapi', 'starlette', 'uvicorn')))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, input=job, capture_output=True, check=True)
    assert out.stdout.decode().strip() == "[]", out.stdout
