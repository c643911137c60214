"""Schemathesis against the live server's /openapi.json, every operation, with every check on
(positive data acceptance, ST202, included): no server error at all (no 5xx: a plan fails fast
or is refused, it never grinds to its deadline's 504), no response that breaks the schema,
every schema-valid request accepted, every invalid one refused. Bounded: 30 examples per
operation, seed 7, small plans; room for every job it queues.

tests/schemathesis_hooks.py keeps positive cases to the server's cross-field rules that JSON
Schema cannot state (joint counts, lower < upper, a real URDF, names that exist) and keeps
plans small; it counts the answers, so the run shows that generated plans reach the solver."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path

from live_server import live_server

TESTS = Path(__file__).resolve().parent


def test_schemathesis_all_checks_and_plans_reach_the_solver(tmp_path):
    schemathesis = shutil.which("schemathesis", path=str(Path(sys.executable).parent)) or shutil.which("schemathesis")
    counts_file = tmp_path / "counts.json"
    rejected_file = tmp_path / "rejected.jsonl"
    env = {**os.environ, "SCHEMATHESIS_HOOKS": "schemathesis_hooks", "PYTHONPATH": str(TESTS),
           "TANDEM_SCHEMATHESIS_COUNTS": str(counts_file), "TANDEM_SCHEMATHESIS_REJECTED": str(rejected_file)}
    # The service's default deadline: small plans fail fast or succeed well within it, also
    # beside a CPU load (at 8 s, one hit it under make test-stress)
    with live_server(jobs_max="5000", job_deadline="2") as server:
        result = subprocess.run(
            [schemathesis, "run", f"{server.url}/openapi.json", "--max-examples", "30", "--seed", "7",
             "--checks", "all", "--request-timeout", "90",
             # A hang is what a response time can show: each plan has its deadline (30 s),
             # and a machine twice as slow and busy must not fail the run (the default is 10 s)
             "--max-response-time", "90",
             # No examples database: every clone and run sends the seed's cases, not the
             # replayed finds of the runs before it
             "--generation-database", "none",
             # DELETE /v1/jobs/{id} cancels and keeps the job (API.md): a GET after it is a 200
             "--exclude-checks", "use_after_free"],
            capture_output=True, text=True, timeout=600, cwd=TESTS, env=env,
        )
    counts = Counter(json.loads(counts_file.read_text()))
    plans = {status: n for key, n in counts.items() for method, path, mode, status in [key.split()]
             if (method, path, mode) == ("POST", "/v1/plan", "positive")}
    cases = sum(counts.values())
    positive_plans = sum(plans.values())
    print(f"schemathesis: {cases} cases sent; POST /v1/plan positive: {positive_plans}, of which "
          f"{plans.get('200', 0)} answered 200 (reached the solver); statuses {plans}")
    rejected = rejected_file.read_text()[:3000] if rejected_file.exists() else ""
    failures = result.stdout[result.stdout.find("= FAILURES ="):]  # each failure, from its first
    assert result.returncode == 0, failures[:6000] + failures[-1500:] + rejected
    assert positive_plans >= 100 and plans.get("200", 0) >= 0.9 * positive_plans, (plans, rejected)
    server_errors = {key: n for key, n in counts.items() if key.rsplit(" ", 1)[1].startswith("5")}
    assert not server_errors, (server_errors, rejected)
