"""Cost of what follows the planning loop, for the examples in both modes, in one process:
the timing (TOPP-RA per segment, its own limit checks, sampling) and the verifier (the
returned samples and a 10x probe against the commanded path, limits and clearances), beside
the planning loop and the whole plan. The verifier's share of the whole plan is what
"succeeded" costs. Run: make bench (or python bench/bench_timing.py)."""

from __future__ import annotations

import json
import time

import schemas
import solver.deliver as deliver_module
from common import EXAMPLES
from solver.plan import plan
from solver.timing import sample, time_segment
from solver.verify import Verifier

REPEAT = 5


class Stopwatch:
    """Wall time spent inside the wrapped functions (reset per plan)."""

    def __init__(self):
        self.seconds = 0.0

    def wrap(self, function):
        def timed(*args, **kwargs):
            started = time.perf_counter()
            try:
                return function(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - started

        return timed


def main() -> None:
    timing, verifying = Stopwatch(), Stopwatch()
    deliver_module.time_segment = timing.wrap(time_segment)
    deliver_module.sample = timing.wrap(sample)
    check = Verifier.check
    Verifier.check = lambda self, *args, **kwargs: verifying.wrap(check)(self, *args, **kwargs)
    print(f"{'request':22s} {'mode':5s} {'samples':>7s} {'plan ms':>8s} {'loop ms':>8s} {'timing ms':>9s} {'verify ms':>9s} "
          f"{'verify share':>12s} {'path deviation (m, rad)':>24s}")
    for name in ("square_two_ur5", "screw_nut_bolt", "reversal_then_mate"):
        body = json.loads((EXAMPLES / f"{name}.json").read_text())
        for mode in ("pinv", "hqp"):
            request = schemas.PlanRequest.model_validate({**body, "mode": mode})
            plan(request)  # warm
            runs = []
            for _ in range(REPEAT):
                timing.seconds = verifying.seconds = 0.0
                started = time.perf_counter()
                trajectory = plan(request)
                runs.append((time.perf_counter() - started, timing.seconds, verifying.seconds))
            total, timed, verified = min(runs)  # the least disturbed run
            deviation = trajectory.metrics.max_path_deviation
            shown = f"{deviation.position:.2e}, {deviation.orientation:.2e}" if deviation else "-"
            print(f"{name:22s} {mode:5s} {len(trajectory.points):7d} {total * 1e3:8.1f} {(total - timed - verified) * 1e3:8.1f} "
                  f"{timed * 1e3:9.1f} {verified * 1e3:9.1f} {verified / total:12.3f} {shown:>24s}")


if __name__ == "__main__":
    main()
