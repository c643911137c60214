"""Cost of the timing step (TOPP-RA over the whole 2-arm path, verification, resampling) for
the 12-joint square plan, beside the planning loop that produced the path, in one process.
Run: make bench (or python bench/bench_timing.py)."""

from __future__ import annotations

import json
from functools import partial

import numpy as np

import schemas
from common import EXAMPLES, best
from solver.clearance import Clearance
from solver.convert import workcell_from_schema
from solver.plan import _criteria, _task_spec, _timed
from solver.planner import Planner, PlannerSettings
from solver.resolve import pinv




def main() -> None:
    print(f"{'request':28s} {'path pts':>8s} {'samples':>8s} {'plan loop ms':>13s} {'timing ms':>10s} {'ratio':>6s} {'duration s':>10s}")
    for name in ("square_two_ur5", "screw_nut_bolt", "reversal_then_mate"):
        request = schemas.PlanRequest.model_validate(json.loads((EXAMPLES / f"{name}.json").read_text()))
        workcell = workcell_from_schema(request.workcell)
        q0 = np.array(request.start)
        settings = PlannerSettings(step=request.timing.sample_period)
        planner = Planner(workcell, Clearance(workcell, []), _criteria(request, workcell, q0),
                          partial(pinv.resolve, self_motion=request.secondary.self_motion), settings)
        tasks = [_task_spec(t) for t in request.tasks]
        planning = best(lambda: planner.plan(q0, tasks))
        outcome = planner.plan(q0, tasks)
        timing = best(lambda: _timed(request, workcell, outcome, settings.step))
        timed = _timed(request, workcell, outcome, settings.step)
        print(f"{name:28s} {len(outcome.path):8d} {len(timed.times):8d} {planning * 1e3:13.1f} {timing * 1e3:10.1f} "
              f"{timing / planning:6.2f} {timed.times[-1]:10.2f}")


if __name__ == "__main__":
    main()
