"""tandem-plan: read a plan request (JSON), write the trajectory (JSON), optionally plot it
or write a viewer page of it.

tandem-plan examples/square_two_ur5.json -o square.json --plot out/ --html square.html
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import pydantic

import schemas
from solver.convert import workcell_from_schema
from solver.errors import InvalidInput
from solver.plan import plan
from solver.planner import Progress

from .terminal import terminal_bar


class ProgressBar:
    """Tasks done, steps and elapsed time on standard error (tqdm), shown once a plan has
    run half a second; nothing when standard error is not a terminal."""

    def __init__(self, task_count: int):
        self.bar = terminal_bar(
            total=task_count,
            unit="task",
            delay=0.5,
            bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} tasks{postfix} [{elapsed}]",
        )

    def __call__(self, progress: Progress) -> None:
        self.bar.set_postfix_str(f"{progress.steps} steps, {progress.stage}", refresh=False)
        self.bar.update(progress.tasks_done - self.bar.n)  # redraws once past the delay

    def close(self) -> None:
        self.bar.close()


def _scene(request: schemas.PlanRequest, trajectory: schemas.Trajectory):
    from schemas.scene import SceneRequest
    from solver.scene import build_scene

    body = {
        "request": json.loads(request.model_dump_json()),
        "trajectory": json.loads(trajectory.model_dump_json()),
    }
    return build_scene(SceneRequest.model_validate(body))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="tandem-plan", description=__doc__.splitlines()[0])
    parser.add_argument("request", type=Path, help="plan request JSON (the body of POST /v1/plan)")
    parser.add_argument(
        "-o", "--output", type=Path, help="trajectory JSON (default: standard output)"
    )
    parser.add_argument(
        "--plot",
        type=Path,
        metavar="DIR",
        help="write relative_path.png, world_path.png, joints.png here",
    )
    parser.add_argument(
        "--html",
        type=Path,
        metavar="FILE",
        help="write a self-contained 3D viewer page of the result (opens with no service)",
    )
    args = parser.parse_args(argv)
    try:
        request = schemas.PlanRequest.model_validate_json(args.request.read_text())
        bar = ProgressBar(len(request.tasks))
        try:
            trajectory = plan(request, progress=bar)
        finally:
            bar.close()
    except (pydantic.ValidationError, InvalidInput) as error:
        print(f"invalid request: {error}", file=sys.stderr)
        return 2
    text = trajectory.model_dump_json(indent=1)
    if args.output:
        args.output.write_text(text)
    else:
        print(text)
    if args.plot or args.html:
        scene = _scene(request, trajectory)
    if args.plot:
        from .figures import plot

        workcell = workcell_from_schema(request.workcell)
        for path in plot(trajectory, scene, workcell, args.plot):
            print(f"wrote {path}", file=sys.stderr)
    if args.html:
        from .embed import standalone_html

        args.html.write_text(standalone_html(request, trajectory, scene))
        print(f"wrote {args.html}", file=sys.stderr)
    summary = (
        f"{trajectory.status}: {len(trajectory.points)} points, {trajectory.metrics.duration:.2f} s"
    )
    print(summary + (f" ({trajectory.reason})" if trajectory.reason else ""), file=sys.stderr)
    return 0 if trajectory.status == "succeeded" else 1


if __name__ == "__main__":
    raise SystemExit(main())
