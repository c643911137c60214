"""The server under one huge answer: a square planned at 1 ms samples and 0.002 speed scales
(~52k samples, a 44 MB trajectory), sent by curl to a live `python -m service`, while this
process probes /healthz every 20 ms. Printed: the answer, its time against the deadline, and
the /healthz latencies. Run with the deadline to try: python bench/bench_service_answers.py [60]."""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
from live import LiveServer  # noqa: E402


def main(deadline: str = "60") -> None:
    body = json.loads((ROOT / "examples" / "square_two_ur5.json").read_text())
    body["timing"] = {"sample_period": 0.001, "velocity_scale": 0.002, "acceleration_scale": 0.002}
    with tempfile.TemporaryDirectory() as scratch, LiveServer(TANDEM_DEADLINE=deadline) as server:
        request = Path(scratch) / "request.json"
        request.write_text(json.dumps(body))
        # curl sends and reads: a client in this process would take the probe's GIL.
        started = time.perf_counter()
        sender = subprocess.Popen(["curl", "-s", "-o", str(Path(scratch) / "answer.json"), "-w", "%{http_code} %{size_download}",
                                   "-H", "content-type: application/json", "--data-binary", f"@{request}",
                                   server.url + "/v1/plan"], stdout=subprocess.PIPE, text=True)
        latencies = []
        with httpx.Client(base_url=server.url, timeout=10) as probe:
            while sender.poll() is None:
                probe_started = time.perf_counter()
                probe.get("/healthz")
                latencies.append(time.perf_counter() - probe_started)
                time.sleep(0.02)
        elapsed = time.perf_counter() - started
        status, size = sender.stdout.read().split()
    latencies.sort()
    print(f"answer {status}, {int(size) / 1e6:.1f} MB, after {elapsed:.2f} s (deadline {deadline} s)")
    print(f"/healthz meanwhile: {len(latencies)} probes, median {latencies[len(latencies) // 2] * 1e3:.1f} ms, "
          f"p99 {latencies[int(len(latencies) * 0.99)] * 1e3:.1f} ms, max {latencies[-1] * 1e3:.1f} ms")


if __name__ == "__main__":
    main(*sys.argv[1:2])
