"""The live service under load (python -m service on a free loopback port, tests/live.py's
LiveServer), four figures against their targets, each PASS or FAIL, then a one-line summary:

1. Idle readers of a large result: a stored job planned to a ~50 MB result (the screw example,
   its screw at --result-turns turns, sampled at 1 ms, with the ROS 2 messages), downloaded
   once in full (its size printed); then 30 raw sockets (a small SO_RCVBUF) each send
   GET /v1/jobs/{id}, read the response's headers and stall, never reading the body. Figure:
   what they add to the server process's RSS (VmRSS of the server process only, not its
   workers; the most of a few samples over ~2 s once all 30 have their headers), target
   <= 300 MB.
2. Long screws vs fast plans: 3 clients post the square example (POST /v1/plan) back to back
   for a window, alone, then while one more client posts long screws back to back (the screw
   example at 16 turns, which the admission sends to the 'long plans' lane; 12 if a 16-turn
   screw gets a 504 here). Figures: the fast plans' goodput (200 answers with status
   succeeded per second) with the screws / alone, target >= 0.70; the 504s among the fast
   plans, target 0.
3. 503 latency under overload: 30 clients post the square as fast as they can for a window;
   most are refused 503 (queue full). Figure: the server's own duration of its 503 answers
   (its access log's duration_ms, read once at the end), median / p99 / max, target max
   <= 5 ms; the clients' median latency of the 503s is printed too.
4. Goodput under overload: the succeeded answers per second of 30 clients, against one
   client posting squares one after another with nothing else running (measured first, same
   window), target >= 0.90: clients that wait a 503's Retry-After before their next request
   (as the API asks), and the flood of figure 3 (clients that never wait: on a 2-core machine
   the clients and the server's event loop then take a core and more from the planner).

Figure 1 runs on its own server (TANDEM_MAX_POINTS and TANDEM_JOB_DEADLINE raised), 2-4 on
one server with the default settings (TANDEM_LOG_LEVEL=info for the access log); each server
has a fresh SQLite jobs file. A benchmark, not a test: it exits 0 whatever the figures.

Run: python bench/bench_service_load.py [--window SECONDS] [--only 1,2,3,4] [--result-turns N]
(--window: every measuring window, 60 s by default, a full run ~5-8 minutes; a smoke run:
--window 8 --only 2,3,4)."""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import socket
import statistics
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from live import LiveServer, descendants, rss_kib, work_in_flight  # noqa: E402

EXAMPLES = ROOT / "examples"
READERS = 30  # figure 1's stalled readers
READERS_MB = 300.0  # what they may add to the server, MB
FAST_CLIENTS = 3  # figure 2's fast plans' clients
SCREW_TURNS = (16.0, 12.0)  # figure 2's long screw, and the fallback if 16 turns gets a 504
GOODPUT_WITH_SCREWS = 0.70
OVERLOAD_CLIENTS = 30  # figures 3 and 4
REFUSAL_MS = 5.0  # the server's duration of a 503, ms at most
OVERLOAD_GOODPUT = 0.90
PLAN_TIMEOUT = 120.0  # s a client waits for one answer (the deadline is 30 s)
SUCCEEDED = b'"status":"succeeded"'
FAILED = b'"status":"failed"'


def example(name: str) -> dict:
    """An example request (tests/planning.py's example(), without importing the planner)."""
    return json.loads((EXAMPLES / f"{name}.json").read_text())


def square_body() -> bytes:
    return json.dumps(example("square_two_ur5")).encode()


def screw_body(turns: float, **timing) -> bytes:
    body = example("screw_nut_bolt")
    screw = [task for task in body["tasks"] if task["type"] == "screw"][-1]
    screw["turns"] = turns
    if timing:
        body["timing"] = {**body.get("timing", {}), **timing}
    return json.dumps(body).encode()


def verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def percentile(values: list[float], fraction: float) -> float:
    ordered = sorted(values)
    return ordered[max(0, math.ceil(fraction * len(ordered)) - 1)]


def succeeded(answer: httpx.Response) -> bool:
    """A 200 whose trajectory's status is succeeded (the payload's first field; the JSON is
    parsed only if the head says neither)."""
    if answer.status_code != 200:
        return False
    head = answer.content[:64]
    if SUCCEEDED in head or FAILED in head:
        return SUCCEEDED in head
    return answer.json().get("status") == "succeeded"


# ---------------------------------------------------------------------------------------
# clients


class Tally:
    """What a group of clients got: (status, succeeded, seconds, ended in the window) each;
    an exception's status is its class name."""

    def __init__(self) -> None:
        self.answers: list[tuple[int | str, bool, float, bool]] = []
        self.cpu = 0.0

    def add(self, status: int | str, ok: bool, seconds: float, in_window: bool) -> None:
        self.answers.append((status, ok, seconds, in_window))

    def goodput(self, window: float) -> float:
        """Succeeded answers per second, those that ended within the window."""
        return sum(1 for _, ok, _, inside in self.answers if ok and inside) / window

    def statuses(self) -> Counter:
        return Counter(status for status, *_ in self.answers)

    def seconds(self, status: int | str) -> list[float]:
        return [s for code, _, s, _ in self.answers if code == status]

    def shown(self) -> str:
        counts = self.statuses()
        failed = sum(1 for code, ok, *_ in self.answers if code == 200 and not ok)
        parts = [f"{code}: {count}" for code, count in sorted(counts.items(), key=str)]
        if failed:
            parts.append(f"of the 200s status failed: {failed}")
        return ", ".join(parts) or "no answers"


def _poster(
    url: str,
    body: bytes,
    window: list[float],
    tally: Tally,
    prefix: str | None,
    start: threading.Event,
    polite: bool = False,
) -> None:
    """POST /v1/plan back to back from the start event until window[0], a monotonic time
    (the last answer may end after it); polite: after a 503, wait its Retry-After first."""
    headers = {"content-type": "application/json"}
    with httpx.Client(base_url=url, timeout=PLAN_TIMEOUT) as client:
        start.wait()
        stop_at, number = window[0], 0
        while time.monotonic() < stop_at:
            if prefix is not None:
                headers["x-request-id"] = f"{prefix}-{number}"
                number += 1
            started = time.monotonic()
            try:
                answer = client.post("/v1/plan", content=body, headers=headers)
                status, ok = answer.status_code, succeeded(answer)
            except httpx.HTTPError as error:
                status, ok = type(error).__name__, False
            ended = time.monotonic()
            tally.add(status, ok, ended - started, ended <= stop_at)
            if polite and status == 503:
                pause = float(answer.headers.get("retry-after", "1"))
                time.sleep(max(0.0, min(pause, stop_at - time.monotonic())))
            if isinstance(status, str):
                time.sleep(0.05)  # not a tight loop of connection errors


def clients(
    url: str,
    body: bytes,
    count: int,
    window: float,
    prefix: str | None = None,
    polite: bool = False,
) -> Tally:
    """count clients posting body back to back for window s, started together; joined.
    tally.cpu: the seconds of CPU this process (the clients) used meanwhile."""
    tally, start, stop_at = Tally(), threading.Event(), [0.0]
    threads = [
        threading.Thread(
            target=_poster,
            args=(
                url,
                body,
                stop_at,
                tally,
                None if prefix is None else f"{prefix}{i}",
                start,
                polite,
            ),
            daemon=True,
        )
        for i in range(count)
    ]
    for thread in threads:
        thread.start()
    time.sleep(0.2)  # every client built
    stop_at[0] = time.monotonic() + window  # read by each client after the start event
    cpu = time.process_time()
    start.set()
    for thread in threads:
        thread.join(window + PLAN_TIMEOUT + 10)
    tally.cpu = time.process_time() - cpu
    return tally


def plan_once(url: str, body: bytes) -> tuple[int, bool, float, str]:
    started = time.monotonic()
    answer = httpx.post(
        url + "/v1/plan",
        content=body,
        timeout=PLAN_TIMEOUT,
        headers={"content-type": "application/json"},
    )
    return answer.status_code, succeeded(answer), time.monotonic() - started, answer.text[:600]


def reason(head: str) -> str:
    """A failed trajectory's reason, from the head of its JSON."""
    found = re.search(r'"reason":\s*"((?:[^"\\]|\\.)*)', head)
    return found.group(1)[:200] if found else "(no reason in its head)"


# ---------------------------------------------------------------------------------------
# 1. idle readers of a large result


def _wait_for_job(url: str, job_id: str, within: float) -> str:
    """The job's final status, from its event stream's done event."""
    give_up = time.monotonic() + within
    while time.monotonic() < give_up:
        try:
            with httpx.stream("GET", f"{url}/v1/jobs/{job_id}/events", timeout=60) as stream:
                done = False
                for line in stream.iter_lines():
                    if line == "event: done":
                        done = True
                    elif done and line.startswith("data:"):
                        return json.loads(line[5:])["status"]
                    if time.monotonic() > give_up:
                        break
        except httpx.HTTPError:
            time.sleep(1)
    raise RuntimeError(f"job {job_id} not done within {within:.0f} s")


def _download(url: str, job_id: str) -> tuple[int, float]:
    """(bytes of GET /v1/jobs/{id} read in full, s)."""
    started, size = time.monotonic(), 0
    with httpx.stream("GET", f"{url}/v1/jobs/{job_id}", timeout=120) as stream:
        stream.raise_for_status()
        for chunk in stream.iter_raw():
            size += len(chunk)
    return size, time.monotonic() - started


def _stalled_reader(port: int, job_id: str) -> socket.socket:
    """A connection that has sent GET /v1/jobs/{id} and will read nothing more than the
    response's headers (its receive buffer as small as the kernel allows)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # before connect: the window
    sock.settimeout(60)
    sock.connect(("127.0.0.1", port))
    sock.sendall(
        f"GET /v1/jobs/{job_id} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n"
        "Accept: application/json\r\n\r\n".encode()
    )
    return sock


def _headers(sock: socket.socket) -> int:
    """Read until the end of the response's headers (a little of the body may come along);
    the status code."""
    received = b""
    while b"\r\n\r\n" not in received:
        piece = sock.recv(512)
        if not piece:
            raise RuntimeError(f"the server closed a reader's connection: {received[:200]!r}")
        received += piece
        if len(received) > 65536:
            raise RuntimeError("no end of headers in 64 kB")
    return int(received.split(b" ", 2)[1])


def figure_readers(turns: float) -> tuple[str, str, bool]:
    folder = tempfile.mkdtemp(prefix="tandem-bench-load-")
    body = screw_body(turns, sample_period=0.001, ros2=True)
    with LiveServer(
        TANDEM_JOBS_DB=f"{folder}/jobs.sqlite",
        TANDEM_MAX_POINTS="400000",
        TANDEM_JOB_DEADLINE="900",
        TANDEM_LOG_LEVEL="warning",
    ) as live:
        started = time.monotonic()
        created = httpx.post(
            f"{live.url}/v1/jobs",
            content=body,
            timeout=60,
            headers={"content-type": "application/json"},
        )
        if created.status_code != 202:
            raise RuntimeError(f"POST /v1/jobs: {created.status_code} {created.text[:300]}")
        job_id = created.json()["id"]
        status = _wait_for_job(live.url, job_id, 960)
        planned = time.monotonic() - started
        if status != "succeeded":
            raise RuntimeError(f"the big job ended {status}")
        size, took = _download(live.url, job_id)
        print(
            f"   the result: {size / 1e6:.1f} MB (screw {turns:g} turns at 1 ms with ROS 2 "
            f"messages, job {status} in {planned:.1f} s, downloaded in {took:.1f} s)"
        )
        pid = live.process.pid
        time.sleep(1.0)
        before = rss_kib(pid, "VmRSS")
        readers = []
        try:
            for _ in range(READERS):
                readers.append(_stalled_reader(live.port, job_id))
            codes = Counter(_headers(sock) for sock in readers)  # the condition: all 30 answered
            samples = []
            for _ in range(10):
                samples.append(rss_kib(pid, "VmRSS"))
                time.sleep(0.2)
            during = max(samples)
            dropped = 0  # a server that closed a stalled reader's connection shows here
            for sock in readers:
                sock.setblocking(False)
                try:
                    if sock.recv(1, socket.MSG_PEEK) == b"":
                        dropped += 1
                except BlockingIOError:
                    pass
                except OSError:
                    dropped += 1
        finally:
            for sock in readers:
                sock.close()
        added = (during - before) / 1024
        ok = added <= READERS_MB and codes == Counter({200: READERS})
        print(
            f"   server RSS {before / 1024:.0f} MB before, {during / 1024:.0f} MB with the "
            f"{READERS} stalled readers (statuses {dict(codes)}"
            f"{f', {dropped} dropped by the server' if dropped else ''})"
        )
        line = (
            f"1. {READERS} idle readers of a {size / 1e6:.0f} MB result add "
            f"{added:.1f} MB to the server (target <= {READERS_MB:.0f} MB): {verdict(ok)}"
        )
        return "1 readers", line, ok


# ---------------------------------------------------------------------------------------
# 2-4 on one server with the default settings


def _screw_loop(url: str, body: bytes, stop: threading.Event, tally: Tally) -> None:
    while not stop.is_set():
        try:
            status, ok, seconds, _ = plan_once(url, body)
        except httpx.HTTPError as error:
            status, ok, seconds = type(error).__name__, False, 0.0
            time.sleep(0.5)
        tally.add(status, ok, seconds, True)


def figure_screws(live: LiveServer, window: float) -> list[tuple[str, str, bool]]:
    square = square_body()
    screw, turns = None, None
    for tried in SCREW_TURNS:
        status, ok, seconds, text = plan_once(live.url, screw_body(tried))
        print(
            f"   a {tried:g}-turn screw alone: {status}"
            f"{' succeeded' if ok else ''} in {seconds:.1f} s"
        )
        if status == 200:
            screw, turns = screw_body(tried), tried
            if not ok:  # still a long plan for the long lane, just not a succeeded one
                print(f"   NOTE: it is a 200 with status failed: {reason(text)}")
            break
        if status != 504:
            raise RuntimeError(f"the {tried:g}-turn screw was refused: {status} {text}")
    if screw is None:
        raise RuntimeError(f"every screw tried ({SCREW_TURNS}) got a 504")
    if turns != SCREW_TURNS[0]:
        print(
            f"   NOTE: a {SCREW_TURNS[0]:g}-turn screw got a 504 on this machine: "
            f"the long plans are {turns:g}-turn screws"
        )

    alone = clients(live.url, square, FAST_CLIENTS, window)
    print(
        f"   fast plans alone ({FAST_CLIENTS} clients, {window:g} s): "
        f"{alone.goodput(window):.2f}/s succeeded ({alone.shown()})"
    )

    screws, stop = Tally(), threading.Event()
    screw_thread = threading.Thread(
        target=_screw_loop, args=(live.url, screw, stop, screws), daemon=True
    )
    screw_thread.start()
    live.wait_for_work("long plans")
    sanity = {}

    def look_at_lanes() -> None:
        time.sleep(window / 2)
        metrics = httpx.get(live.url + "/metrics", timeout=10).text
        sanity["long"] = work_in_flight(metrics, "long plans")
        sanity["plan"] = work_in_flight(metrics, "plan")

    looker = threading.Thread(target=look_at_lanes, daemon=True)
    looker.start()
    shared = clients(live.url, square, FAST_CLIENTS, window)
    stop.set()
    looker.join(10)
    screw_thread.join(PLAN_TIMEOUT)
    print(
        f"   mid-window: work_in_flight 'long plans' {sanity.get('long', float('nan')):g}, "
        f"'plan' {sanity.get('plan', float('nan')):g}"
    )
    print(
        f"   fast plans with {turns:g}-turn screws: {shared.goodput(window):.2f}/s succeeded "
        f"({shared.shown()})"
    )
    screw_times = screws.seconds(200)
    print(
        f"   the screws: {screws.shown()}"
        f"{f', median {statistics.median(screw_times):.1f} s' if screw_times else ''}"
    )
    ratio = shared.goodput(window) / alone.goodput(window) if alone.goodput(window) else 0.0
    timeouts = alone.statuses()[504] + shared.statuses()[504]
    refused = alone.statuses()[503] + shared.statuses()[503]
    return [
        (
            "2 goodput",
            f"2. fast goodput with long screws / alone: {ratio:.2f} (target >= "
            f"{GOODPUT_WITH_SCREWS:.2f}): {verdict(ratio >= GOODPUT_WITH_SCREWS)}",
            ratio >= GOODPUT_WITH_SCREWS,
        ),
        (
            "2 no 504s",
            f"2. 504s among the fast plans: {timeouts} (target 0; 503s: {refused}): "
            f"{verdict(timeouts == 0)}",
            timeouts == 0,
        ),
    ]


def _access_lines(live: LiveServer, prefix: str, expected: int) -> list[dict]:
    """The access log's lines of the requests whose id starts with prefix, once `expected`
    of them are written (each as its answer ends), bounded."""
    give_up = time.monotonic() + 30
    while True:
        lines = []
        for line in live.output().splitlines():
            if f'"request_id": "{prefix}' in line and '"tandem.access"' in line:
                try:
                    lines.append(json.loads(line))
                except ValueError:
                    pass
        if len(lines) >= expected or time.monotonic() > give_up:
            return lines
        time.sleep(0.2)


def cpu_seconds(pid: int) -> float:
    """The process's user + system CPU time so far (/proc/<pid>/stat), 0 once it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def server_cpu(live: LiveServer) -> dict[str, float]:
    """CPU seconds so far of the server process and of its worker processes (all of them)."""
    pid = live.process.pid
    return {"server": cpu_seconds(pid), "workers": sum(cpu_seconds(c) for c in descendants(pid))}


def shares(before: dict[str, float], after: dict[str, float], window: float) -> str:
    return ", ".join(f"the {k} {(after[k] - before[k]) / window:.2f}" for k in before)


def figure_overload(live: LiveServer, window: float, only: set[int]) -> list[tuple[str, str, bool]]:
    square = square_body()
    used = server_cpu(live)
    single = clients(live.url, square, 1, window) if 4 in only else None
    if single is not None:
        print(
            f"   one client back to back ({window:g} s): {single.goodput(window):.2f}/s "
            f"succeeded ({single.shown()}); cores used: the client {single.cpu / window:.2f}, "
            f"{shares(used, server_cpu(live), window)}"
        )
    prefix = f"overload{int(time.time())}-"
    used = server_cpu(live)
    crowd = clients(live.url, square, OVERLOAD_CLIENTS, window, prefix=prefix)
    print(
        f"   {OVERLOAD_CLIENTS} clients as fast as they can, ignoring Retry-After ({window:g} "
        f"s): {crowd.goodput(window):.2f}/s succeeded ({crowd.shown()}); cores used: the "
        f"clients {crowd.cpu / window:.2f}, {shares(used, server_cpu(live), window)}"
    )
    polite = None
    if 4 in only:
        used = server_cpu(live)
        polite = clients(live.url, square, OVERLOAD_CLIENTS, window, polite=True)
        print(
            f"   {OVERLOAD_CLIENTS} clients waiting Retry-After after a 503 ({window:g} s): "
            f"{polite.goodput(window):.2f}/s succeeded ({polite.shown()}); cores used: the "
            f"clients {polite.cpu / window:.2f}, {shares(used, server_cpu(live), window)}"
        )
    results = []
    if 3 in only:
        answered = sum(1 for status, *_ in crowd.answers if isinstance(status, int))
        lines = _access_lines(live, prefix, answered)
        refusals = [line["duration_ms"] for line in lines if line.get("status") == 503]
        others = Counter(line.get("status") for line in lines if line.get("status") != 503)
        client_503 = crowd.seconds(503)
        if not refusals:
            results.append(
                (
                    "3 503 latency",
                    "3. 503 latency: no 503 in the access log "
                    f"({len(lines)} lines of {answered} answers): FAIL",
                    False,
                )
            )
        else:
            median, p99, worst = (
                statistics.median(refusals),
                percentile(refusals, 0.99),
                max(refusals),
            )
            print(
                f"   the server's 503s: {len(refusals)} in its log (of {len(lines)} lines, "
                f"{answered} answers; the others {dict(others)}); the clients' median "
                f"503 latency {statistics.median(client_503 or [math.nan]) * 1e3:.1f} ms"
            )
            over = sum(1 for duration in refusals if duration > REFUSAL_MS)
            print(f"   {over} of the {len(refusals)} 503s took the server over {REFUSAL_MS:g} ms")
            ok = worst <= REFUSAL_MS
            note = ""
            if not ok and p99 <= REFUSAL_MS:
                note = f" (max fails, p99 holds <= {REFUSAL_MS:g} ms)"
            line = (
                f"3. the server's 503 duration: median {median:.2f} ms, p99 {p99:.2f} ms, "
                f"max {worst:.2f} ms (target max <= {REFUSAL_MS:g} ms): {verdict(ok)}{note}"
            )
            results.append(("3 503 latency", line, ok))
    if single is not None and polite is not None:
        base = single.goodput(window)
        for name, crowd_of in (("waiting Retry-After", polite), ("a flood", crowd)):
            ratio = crowd_of.goodput(window) / base if base else 0.0
            ok = ratio >= OVERLOAD_GOODPUT
            line = (
                f"4. goodput under overload ({OVERLOAD_CLIENTS} clients, {name}) / back to "
                f"back: {crowd_of.goodput(window):.2f} / {base:.2f} per s = {ratio:.2f} "
                f"(target >= {OVERLOAD_GOODPUT:.2f}): {verdict(ok)}"
            )
            results.append((f"4 overload goodput, {name}", line, ok))
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--window", type=float, default=60.0, help="s of every measuring window (default 60)"
    )
    parser.add_argument(
        "--only",
        default="1,2,3,4",
        help="the figures to measure, comma-separated (default 1,2,3,4)",
    )
    parser.add_argument(
        "--result-turns",
        type=float,
        default=3.0,
        help="figure 1: the big result's screw turns (default 3: ~55 MB)",
    )
    options = parser.parse_args()
    only = {int(item) for item in options.only.split(",") if item.strip()}
    window = options.window
    figures: list[tuple[str, str, bool]] = []
    begun = time.monotonic()

    def attempt(numbers: str, run) -> None:
        started = time.monotonic()
        try:
            figures.extend(run())
        except Exception as error:  # a benchmark reports, it does not stop
            figures.append(
                (
                    f"{numbers} error",
                    f"{numbers}. not measured: {type(error).__name__}: {error}",
                    False,
                )
            )
        print(f"   ({time.monotonic() - started:.0f} s)")

    if 1 in only:
        print("1. idle readers of a large result")
        attempt("1", lambda: [figure_readers(options.result_turns)])
    if only & {2, 3, 4}:
        folder = tempfile.mkdtemp(prefix="tandem-bench-load-")
        try:
            with LiveServer(
                TANDEM_JOBS_DB=f"{folder}/jobs.sqlite", TANDEM_LOG_LEVEL="info"
            ) as live:
                plan_once(live.url, square_body())  # warm
                if 2 in only:
                    print("2. long screws vs fast plans")
                    attempt("2", lambda: figure_screws(live, window))
                if only & {3, 4}:
                    print("3-4. overload")
                    attempt("3-4", lambda: figure_overload(live, window, only))
        except Exception as error:
            figures.append(
                ("2-4 error", f"2-4. not measured: {type(error).__name__}: {error}", False)
            )
    print()
    for _, line, _ in figures:
        print(line)
    passed = sum(1 for *_, ok in figures if ok)
    print(
        f"summary: {passed}/{len(figures)} PASS "
        f"({', '.join(f'{name} {verdict(ok)}' for name, _, ok in figures)}) "
        f"in {time.monotonic() - begun:.0f} s"
    )


if __name__ == "__main__":
    main()
    sys.exit(0)
