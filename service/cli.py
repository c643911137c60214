"""tandem-plan: read a plan request (JSON), write the trajectory (JSON), optionally plot it.

tandem-plan examples/square_two_ur5.json -o square.json --plot out/
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pydantic

import schemas
from solver.convert import workcell_from_schema
from solver.errors import InvalidInput
from solver.jacobians import KinematicState
from solver.plan import plan


def _path_figure(plt, file: Path, title: str, paths: list[tuple[str, np.ndarray]]) -> Path:
    """Paths in 3D at equal scales (a square looks square), each start marked."""
    figure = plt.figure(figsize=(6, 5))
    axes = figure.add_subplot(projection="3d")
    for label, xyz in paths:
        axes.plot(xyz[:, 0], xyz[:, 1], xyz[:, 2], label=label)
        axes.scatter(*xyz[0], marker="o")
    everything = np.vstack([xyz for _, xyz in paths])
    center = everything.mean(axis=0)
    half = max(np.ptp(everything, axis=0).max() / 2, 1e-3) * 1.1
    axes.set(
        xlim=(center[0] - half, center[0] + half),
        ylim=(center[1] - half, center[1] + half),
        zlim=(center[2] - half, center[2] + half),
    )
    axes.set(xlabel="x (m)", ylabel="y (m)", zlabel="z (m)", title=title)
    axes.legend()
    figure.tight_layout()
    figure.savefig(file, dpi=110)
    plt.close(figure)
    return file


def plot(
    request: schemas.PlanRequest, trajectory: schemas.Trajectory, directory: Path
) -> list[Path]:
    """The paper's figs. 4 and 5 (tool 2's path in tool 1's frame and in the world) and the
    joint positions over time, as PNGs."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise SystemExit("--plot needs matplotlib: pip install 'tandem[plot]'") from None
    directory.mkdir(parents=True, exist_ok=True)
    workcell = workcell_from_schema(request.workcell)
    q = np.array([p.positions for p in trajectory.points])
    t = np.array([p.time_from_start for p in trajectory.points])
    states = [KinematicState(workcell, x) for x in q]
    relative = np.array([s.relative_pose.translation for s in states])
    world = np.array(
        [[s.tool_poses[0].translation.copy(), s.tool_poses[1].translation.copy()] for s in states]
    )
    written = [
        _path_figure(
            plt,
            directory / "relative_path.png",
            "Tool 2 in tool 1's frame (fig. 4)",
            [("tool 2", relative)],
        ),
        _path_figure(
            plt,
            directory / "world_path.png",
            "Tools in the world frame (fig. 5)",
            [("tool 1", world[:, 0]), ("tool 2", world[:, 1])],
        ),
    ]
    figure, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    second = workcell.arm_slices[1].start  # shared joints (a torso) are drawn with arm 1's
    for k, name in enumerate(trajectory.joint_names):
        axes[0 if k < second else 1].plot(t, q[:, k], label=name)
    for ax, arm in zip(axes, workcell.arms):
        ax.set(ylabel=f"{arm.name} (rad or m)")
        ax.legend(fontsize=6, ncol=3)
    axes[1].set(xlabel="time (s)")
    figure.suptitle(f"Joint positions ({trajectory.mode}, {trajectory.status})")
    figure.tight_layout()
    figure.savefig(directory / "joints.png", dpi=110)
    plt.close(figure)
    written.append(directory / "joints.png")
    return written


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
    args = parser.parse_args(argv)
    try:
        request = schemas.PlanRequest.model_validate_json(args.request.read_text())
        trajectory = plan(request)
    except pydantic.ValidationError as error:
        print(f"invalid request: {error}", file=sys.stderr)
        return 2
    except InvalidInput as error:
        print(f"invalid request: {error}", file=sys.stderr)
        return 2
    text = trajectory.model_dump_json(indent=1)
    if args.output:
        args.output.write_text(text)
    else:
        print(text)
    if args.plot:
        for path in plot(request, trajectory, args.plot):
            print(f"wrote {path}", file=sys.stderr)
    summary = (
        f"{trajectory.status}: {len(trajectory.points)} points, {trajectory.metrics.duration:.2f} s"
    )
    print(summary + (f" ({trajectory.reason})" if trajectory.reason else ""), file=sys.stderr)
    return 0 if trajectory.status == "succeeded" else 1


if __name__ == "__main__":
    raise SystemExit(main())
