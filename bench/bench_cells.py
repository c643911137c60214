"""The cells benchmark: feasible-by-construction cells over six robot pairs in two tiers, and
cells infeasible on purpose, planned in both modes by a live `python -m service` at its
default deadline (bench/cells.py builds and checks them on the original URDFs).

Reported: per pair and mode, the feasible cells that succeeded in each tier; the infeasible
ones that failed with their known kind (and cause); the failure kinds met; compute-time
percentiles (the request's wall time, timing and verification included); 5xx and 504s.
A succeeded answer is also checked here: its last sample's T_R, by this module's own
kinematics, is the task's last target within the tolerances asked.

Run: make bench, or python bench/bench_cells.py [--cells 2] [--seed 0] [--pairs ur5+ur5 ...]
[--modes hqp pinv] [--json out.json]. The public seeds are 0 (the default) and 1; other seeds
check it."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import Counter, defaultdict
from pathlib import Path

import httpx
import numpy as np
import pinocchio as pin

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "bench"))
import cells  # noqa: E402
from live import LiveServer  # noqa: E402

LIMIT_ROUNDING = 1e-9  # rad (m): a limit crossed by less is rounding (as the service counts it)
TIMEOUT = 120.0  # s a client waits for one answer (the service's deadline is shorter)


def generate(pairs, per_task: int, seed: int) -> list[cells.Cell]:
    """`per_task` cells per pair, tier and task (seeds from `seed` * 1000 on, skipping the
    ones with no witness), and one infeasible cell per pair and cause."""
    out = []
    for first, second in pairs:
        for tier in cells.TIERS:
            for task in cells.TASKS:
                found, k = 0, seed * 1000
                while found < per_task and k < seed * 1000 + 4 * per_task + 4:
                    cell = cells.feasible_cell(first, second, tier, task, k)
                    k += 1
                    if cell is not None:
                        out.append(cell)
                        found += 1
        for cause in cells.INFEASIBLE:
            for k in range(seed * 1000, seed * 1000 + 4):
                cell = cells.infeasible_cell(first, second, cause, k)
                if cell is not None:
                    out.append(cell)
                    break
    return out


def _saved(cell: cells.Cell) -> dict:
    fields = ("pair", "tier", "task", "seed", "request", "expected", "cause", "note")
    return {k: getattr(cell, k) for k in fields}


def _cell(saved: dict) -> cells.Cell:
    return cells.Cell(**{**saved, "pair": tuple(saved["pair"])})


def _pose(d: dict) -> pin.SE3:
    p, o = d["position"], d["orientation"]
    q = pin.Quaternion(o["w"], o["x"], o["y"], o["z"])
    q.normalize()
    return pin.SE3(q.toRotationMatrix(), np.array([p["x"], p["y"], p["z"]]))


def final_target(cell: cells.Cell) -> pin.SE3 | None:
    """The last task's end pose of T_R, from the request alone."""
    tasks = cell.request["tasks"]
    last = tasks[-1]
    if last["type"] == "approach":
        return _pose(last["target"])
    if last["type"] == "move":
        return _pose(last["waypoints"][-1])
    if last["type"] == "screw" and len(tasks) > 1 and tasks[0]["type"] == "approach":
        mate = _pose(tasks[0]["target"])
        axis = [last["axis"][k] for k in "xyz"]
        point = [last.get("point", {}).get(k, 0.0) for k in "xyz"]
        *_, end = cells.screw_poses(mate, axis, point, last["pitch"], last["turns"])
        return end
    return None


def check_end(cell: cells.Cell, answer: dict) -> str | None:
    """None, or why the succeeded answer's last sample misses the last target."""
    target = final_target(cell)
    if target is None:
        return None
    robots = cell.request["workcell"]["robots"]
    base = robots[1]["base"]["position"]
    pair = cells.Pair(*cell.pair, base["x"], base["y"])
    q = np.array(answer["points"][-1]["positions"])
    error = pin.log6(pair.relative(q).inverse() * target).vector
    position, orientation = np.linalg.norm(error[:3]), np.linalg.norm(error[3:])
    tolerances = cell.request.get("tolerances", {})
    # the goal tolerances (defaults 1 mm, 0.01 rad) and a little for the screw's end
    if position > tolerances.get("position", 1e-3) * 2 or orientation > tolerances.get("orientation", 1e-2) * 2:
        return f"last sample {position * 1e3:.2f} mm / {orientation:.4f} rad from the target"
    return None


def run(server_url: str, plan_cells: list[cells.Cell], modes) -> list[dict]:
    rows = []
    with httpx.Client(base_url=server_url, timeout=TIMEOUT) as client:
        for cell in plan_cells:
            for mode in modes:
                body = {**cell.request, "mode": mode}
                started = time.perf_counter()
                response = client.post("/v1/plan", json=body)
                elapsed = time.perf_counter() - started
                row = {
                    "cell": cell.label,
                    "pair": "+".join(cell.pair),
                    "tier": cell.tier,
                    "task": cell.task,
                    "mode": mode,
                    "expected": cell.expected,
                    "expected_cause": cell.cause,
                    "http": response.status_code,
                    "seconds": elapsed,
                    "note": cell.note,
                }
                if response.status_code == 200:
                    answer = response.json()
                    failure = answer.get("failure") or {}
                    row.update(
                        warnings=answer.get("warnings", []),
                        limit_violation=answer["metrics"]["max_joint_limit_violation"],
                        status=answer["status"],
                        kind=failure.get("kind"),
                        cause=failure.get("cause"),
                        detail=failure.get("detail"),
                    )
                    if answer["status"] == "succeeded":
                        row["end_check"] = check_end(cell, answer)
                else:
                    row.update(status=f"http {response.status_code}", kind=None, cause=None,
                               detail=response.text[:300])
                row["ok"] = _as_expected(cell, row)
                rows.append(row)
                print(f"{cell.label:42s} {mode:5s} {row['status']:10s} {row.get('kind') or '':12s} "
                      f"{elapsed:6.2f} s {'ok' if row['ok'] else 'MISS'}  {(row.get('detail') or '')[:90]}",
                      flush=True)
    return rows


def _as_expected(cell: cells.Cell, row: dict) -> bool:
    if cell.expected == "succeeded":  # and runnable: pinv's succeeded may cross a limit
        return (
            row["status"] == "succeeded"
            and not row.get("end_check")
            and row.get("limit_violation", 0.0) <= LIMIT_ROUNDING
        )
    if cell.expected in ("start_limits", "joint_limits") and row["mode"] == "pinv":
        # pinv has no hard limits (API.md v1.1): its answer must say they are crossed
        said = any("joint limits exceeded" in w for w in row.get("warnings", []))
        return said or row["kind"] in ("start_limits", "joint_limits")
    if row["status"] != "failed":
        return False
    if cell.cause is not None and row.get("cause") == cell.cause:
        return True
    return row["kind"] == cell.expected and (cell.cause is None or row.get("cause") in (None, cell.cause))


def _outcome(row: dict) -> str:
    if row["status"] == "succeeded" and row.get("limit_violation", 0.0) > LIMIT_ROUNDING:
        return "succeeded past a limit"
    if row.get("end_check"):
        return "succeeded off its target"
    kind = row.get("kind") or row["status"]
    return f"{kind}/{row['cause']}" if row.get("cause") else kind


def percentile(values, p: float) -> float:
    if not values:
        return math.nan
    values = sorted(values)
    return values[min(len(values) - 1, int(round(p / 100 * (len(values) - 1))))]


def report(rows: list[dict]) -> str:
    lines = []
    groups = defaultdict(list)
    for row in rows:
        groups[(row["pair"], row["mode"])].append(row)
    header = f"{'pair':16s} {'mode':5s} {'ordinary':>10s} {'close':>10s} {'infeasible':>11s}  failures"
    lines += [header, "-" * len(header)]
    totals = defaultdict(lambda: [0, 0])
    for (pair, mode), group in sorted(groups.items()):
        cols = []
        for tier in ("ordinary", "close", "infeasible"):
            tier_rows = [r for r in group if r["tier"] == tier]
            good = sum(r["ok"] for r in tier_rows)
            totals[(mode, tier)][0] += good
            totals[(mode, tier)][1] += len(tier_rows)
            cols.append(f"{good}/{len(tier_rows)}")
        kinds = Counter(
            f"{r['task']}:{_outcome(r)}" for r in group if not r["ok"]
        )
        lines.append(f"{pair:16s} {mode:5s} {cols[0]:>10s} {cols[1]:>10s} {cols[2]:>11s}  "
                     + ", ".join(f"{k} x{v}" for k, v in sorted(kinds.items())))
    lines.append("")
    for mode in sorted({r["mode"] for r in rows}):
        parts = []
        for tier in ("ordinary", "close", "infeasible"):
            good, count = totals[(mode, tier)]
            parts.append(f"{tier} {good}/{count} ({good / max(count, 1):.0%})")
        seconds = [r["seconds"] for r in rows if r["mode"] == mode]
        parts.append(f"compute p50 {percentile(seconds, 50):.2f} s, p90 {percentile(seconds, 90):.2f} s, "
                     f"max {max(seconds):.2f} s")
        lines.append(f"{mode}: " + "; ".join(parts))
    server_errors = sum(1 for r in rows if r["http"] >= 500)
    timeouts = sum(1 for r in rows if r["http"] == 504)
    wrong_ends = sum(1 for r in rows if r.get("end_check"))
    lines.append(f"5xx: {server_errors} (504: {timeouts}); succeeded answers off their target: {wrong_ends}")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cells", type=int, default=2, help="cells per pair, tier and task")
    parser.add_argument("--seed", type=int, default=0, help="public seeds: 0 and 1")
    parser.add_argument("--pairs", nargs="*", default=None, help="e.g. ur5+ur5 panda+panda")
    parser.add_argument("--modes", nargs="*", default=["hqp", "pinv"])
    parser.add_argument("--json", type=Path, default=None, help="write every row here")
    parser.add_argument("--save", type=Path, default=None, help="write the cells built here")
    parser.add_argument("--load", type=Path, default=None, help="plan the cells saved here")
    args = parser.parse_args()
    pairs = cells.PAIRS if not args.pairs else [tuple(p.split("+")) for p in args.pairs]
    started = time.perf_counter()
    if args.load:
        plan_cells = [_cell(d) for d in json.loads(args.load.read_text())]
    else:
        plan_cells = generate(pairs, args.cells, args.seed)
    print(f"{len(plan_cells)} cells built and checked in {time.perf_counter() - started:.0f} s", flush=True)
    if args.save:
        args.save.write_text(json.dumps([_saved(c) for c in plan_cells]))
    with LiveServer() as server:
        rows = run(server.url, plan_cells, args.modes)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    print()
    print(report(rows))


if __name__ == "__main__":
    main()
