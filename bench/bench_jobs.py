"""Stored jobs against /v1/plan on a live service (python -m service, a fresh SQLite file):
for each example, the wall time of POST /v1/plan and of a job (POST /v1/jobs to its `done`
event), median of 5, and their difference (the jobs' overhead: queueing in the store, the
claim poll, progress writes, compression, the event stream's 0.1 s poll); the event stream's
rate on the longest one; and what the store keeps per plan (zlib of the trajectory JSON)
against the JSON itself. Run: python bench/bench_jobs.py (or make bench)."""

from __future__ import annotations

import json
import sqlite3
import statistics
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from live import LiveServer  # noqa: E402

EXAMPLES = ["square_two_ur5", "screw_nut_bolt", "carry_box_two_ur5"]
RUNS = 5


def _job(url: str, body: dict) -> tuple[float, int, str]:
    """(seconds from POST to the done event, events received, job id)."""
    started = time.perf_counter()
    job_id = httpx.post(f"{url}/v1/jobs", json=body, timeout=60).json()["id"]
    events = 0
    with httpx.stream("GET", f"{url}/v1/jobs/{job_id}/events", timeout=120) as stream:
        for line in stream.iter_lines():
            if line.startswith("event: "):
                events += 1
                if line == "event: done":
                    break
    return time.perf_counter() - started, events, job_id


def _plan(url: str, body: dict) -> tuple[float, int]:
    started = time.perf_counter()
    answer = httpx.post(f"{url}/v1/plan", json=body, timeout=120)
    return time.perf_counter() - started, len(answer.content)


def main() -> None:
    folder = tempfile.mkdtemp(prefix="tandem-bench-jobs-")
    database = f"{folder}/jobs.sqlite"
    rows = []
    with LiveServer(TANDEM_JOBS_DB=database, TANDEM_LOG_LEVEL="warning") as live:
        for name in EXAMPLES:
            body = json.loads((ROOT / "examples" / f"{name}.json").read_text())
            _plan(live.url, body), _job(live.url, body)  # warm
            plans = [_plan(live.url, body) for _ in range(RUNS)]
            jobs = [_job(live.url, body) for _ in range(RUNS)]
            plan_s = statistics.median(p[0] for p in plans)
            job_s = statistics.median(j[0] for j in jobs)
            rate = statistics.median(j[1] / j[0] for j in jobs)
            with sqlite3.connect(database) as db:
                stored = db.execute(
                    "select length(result), length(request) from jobs where id = ?", (jobs[-1][2],)
                ).fetchone()
            rows.append((name, plan_s, job_s, rate, plans[-1][1], stored[0], stored[1]))
    print(f"{'example':20} {'/v1/plan':>9} {'job':>9} {'overhead':>9} {'events/s':>9} "
          f"{'JSON':>9} {'stored':>9} {'ratio':>6}")
    for name, plan_s, job_s, rate, json_bytes, result_bytes, request_bytes in rows:
        print(f"{name:20} {plan_s:8.3f}s {job_s:8.3f}s {job_s - plan_s:+8.3f}s {rate:9.1f} "
              f"{json_bytes / 1e3:7.0f}kB {(result_bytes + request_bytes) / 1e3:7.0f}kB "
              f"{(result_bytes + request_bytes) / json_bytes:6.2f}")
    size = Path(database).stat().st_size + sum(p.stat().st_size for p in Path(folder).glob("*-wal"))
    print(f"the store after {len(EXAMPLES) * (RUNS + 1)} jobs: {size / 1e6:.1f} MB on disk")


if __name__ == "__main__":
    main()
