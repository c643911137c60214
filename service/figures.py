"""The CLI's figures (`tandem-plan --plot DIR`), drawn for people:

- relative_path.png (the paper's fig. 4): tool 2 in tool 1's frame in 3D, the commanded path
  beside the returned one, with orientation frames along it, so a screw's turns show;
- world_path.png (fig. 5): both arms drawn at key instants, the tools' paths, bases and ends;
- joints.png: positions, velocities and accelerations of every joint as shares of their
  limits, on shared time axes with the segments marked.

Legends sit outside the axes, so they cover no data."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

import schemas
from schemas.scene import Scene
from solver.workcell import Workcell

if TYPE_CHECKING:
    from matplotlib.figure import Figure

ARM_COLORS = ("#3f7fd0", "#e08a2c")
AXIS_COLORS = ("#d62728", "#2ca02c", "#1f5fd6")
COMMANDED = "#2a9d4b"
FRAMES_DRAWN = 24  # orientation frames along the returned relative path
KEY_INSTANTS = 4  # arm poses drawn on fig. 5


def _equal_axes(axes, points: np.ndarray) -> None:
    """Equal scales on x, y and z (a square looks square)."""
    center = (points.max(axis=0) + points.min(axis=0)) / 2
    half = max(np.ptp(points, axis=0).max() / 2, 1e-3) * 1.1
    axes.set(
        xlim=(center[0] - half, center[0] + half),
        ylim=(center[1] - half, center[1] + half),
        zlim=(center[2] - half, center[2] + half),
    )
    axes.set_box_aspect((1, 1, 1))


def _triads(axes, origins: np.ndarray, rotations: np.ndarray, size: float) -> None:
    for k, color in enumerate(AXIS_COLORS):
        directions = rotations[:, :, k] * size
        axes.quiver(*origins.T, *directions.T, color=color, linewidth=0.8, arrow_length_ratio=0.0)


def _relative_panel(axes, positions, rotations, commanded, title: str, trace: bool) -> None:
    """Tool 2's returned path, the commanded one, frames along it; with `trace`, also the
    path of a point on tool 2's x axis, whose helix shows a screw's turns."""
    for k, path in enumerate(commanded):
        axes.plot(
            *path.T, "--", color=COMMANDED, linewidth=1.2, label="commanded" if k == 0 else None
        )
    axes.plot(*positions.T, color=ARM_COLORS[1], linewidth=1.6, label="returned (tool 2)")
    axes.scatter(*positions[0], color="black", marker="o", s=30, label="start")
    axes.scatter(*positions[-1], color="black", marker="X", s=40, label="end")
    everything = np.vstack([positions, *commanded])
    size = max(np.ptp(everything, axis=0).max(), 1e-3) * (0.15 if trace else 0.06)
    rows = np.unique(np.linspace(0, len(positions) - 1, FRAMES_DRAWN).astype(int))
    _triads(axes, positions[rows], rotations[rows], size)
    if trace:
        rim = positions + rotations[:, :, 0] * size
        axes.plot(*rim.T, color="#7b2cbf", linewidth=0.9, label="a point on tool 2's x axis")
        everything = np.vstack([everything, rim])
    _equal_axes(axes, everything)
    axes.set(xlabel="x (m)", ylabel="y (m)", zlabel="z (m)", title=title)


def relative_figure(plt, relative: list[pin.SE3], trajectory, scene: Scene):
    """The whole relative path, and beside it the first screw on its own scale."""
    positions = np.array([T.translation for T in relative])
    rotations = np.array([T.rotation for T in relative])
    tool1 = [p for p in scene.commanded if p.frame == "tool1"]
    screws = [p for p in tool1 if p.type == "screw"]
    figure = plt.figure(figsize=(13 if screws else 8, 6.5), layout="constrained")
    axes = figure.add_subplot(1, 2 if screws else 1, 1, projection="3d")
    _relative_panel(
        axes, positions, rotations, [np.array(p.positions) for p in tool1], "the whole path", False
    )
    if screws:
        segment = trajectory.segments[screws[0].segment]
        span = slice(segment.start_index, segment.end_index + 1)
        zoom = figure.add_subplot(1, 2, 2, projection="3d")
        _relative_panel(
            zoom,
            positions[span],
            rotations[span],
            [np.array(screws[0].positions)],
            f"the screw (task {segment.task}) on its own scale",
            True,
        )
    for color, name in zip(AXIS_COLORS, "xyz"):
        axes.plot([], [], color=color, label=f"tool 2's {name} axis")
    figure.suptitle("Tool 2 in tool 1's frame (fig. 4), with orientation frames along the path")
    handles, labels = [], []
    for ax in figure.axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            if label not in labels:
                handles.append(handle)
                labels.append(label)
    figure.legend(handles, labels, loc="outside right center", fontsize=8)
    return figure


def _skeleton(workcell: Workcell, q: np.ndarray, arm: int) -> np.ndarray:
    """The arm's joint origins from its base to its tool frame, at q (world)."""
    model, data = workcell.model, workcell.data
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    ids = workcell.chain_joint_ids(arm)
    base = workcell.arms[arm].base if not workcell.shared else workcell.shared_base
    points = [base.translation] + [data.oMi[j].translation for j in ids]
    points.append(data.oMf[workcell.tool_frame_ids[arm]].translation)
    return np.array(points)


def world_figure(plt, workcell: Workcell, q: np.ndarray, scene: Scene):
    figure = plt.figure(figsize=(8, 6.5), layout="constrained")
    axes = figure.add_subplot(projection="3d")
    instants = np.unique(np.linspace(0, len(q) - 1, KEY_INSTANTS).astype(int))
    drawn = []
    for arm in (0, 1):
        name = workcell.arms[arm].name
        for n, k in enumerate(instants):
            bones = _skeleton(workcell, q[k], arm)
            drawn.append(bones)
            alpha = 0.25 + 0.75 * n / max(len(instants) - 1, 1)
            axes.plot(
                *bones.T,
                "-o",
                color=ARM_COLORS[arm],
                alpha=alpha,
                markersize=3,
                linewidth=2.5,
                label=f"{name} at key instants" if n == 0 else None,
            )
        axes.scatter(*drawn[-1][0], color=ARM_COLORS[arm], marker="s", s=60, label=f"{name} base")
        path = np.array(scene.tool_paths[arm])
        drawn.append(path)
        axes.plot(
            *path.T, color=ARM_COLORS[arm], linewidth=1.0, linestyle=":", label=f"{name} tool path"
        )
        axes.scatter(
            *path[-1],
            color=ARM_COLORS[arm],
            marker="X",
            s=50,
            edgecolor="black",
            label=f"{name} tool end",
        )
    for obstacle in scene.obstacles:
        if obstacle["type"] == "sphere":
            c, r = obstacle["center"], obstacle["radius"]
            u, v = np.mgrid[0 : 2 * np.pi : 16j, 0 : np.pi : 9j]
            axes.plot_wireframe(
                c["x"] + r * np.cos(u) * np.sin(v),
                c["y"] + r * np.sin(u) * np.sin(v),
                c["z"] + r * np.cos(v),
                color="#b03030",
                linewidth=0.4,
            )
    _equal_axes(axes, np.vstack(drawn))
    axes.set(xlabel="x (m)", ylabel="y (m)", zlabel="z (m)")
    axes.set_title("Both arms in the world (fig. 5), lighter = earlier")
    figure.legend(loc="outside right center", fontsize=8)
    return figure


def _shares(values: np.ndarray, lower, upper, bound) -> tuple[np.ndarray, list[bool]]:
    """Positions as a share of their range (0 lower, 1 upper; a continuous joint is left
    out); velocities and accelerations as a share of their limit (+-1)."""
    if lower is None:
        return values / np.asarray(bound), [True] * values.shape[1]
    lo = np.array([np.nan if v is None else v for v in lower])
    hi = np.array([np.nan if v is None else v for v in upper])
    return (values - lo) / (hi - lo), [bool(np.isfinite(x)) for x in lo]


def _segment_marks(ax, starts: list[tuple[float, str]], named: bool) -> None:
    """A dotted line at each segment's start; on the top row its type, staggered, so short
    segments' names do not overlap."""
    for k, (time, kind) in enumerate(starts):
        ax.axvline(time, color="#888", linewidth=0.7, linestyle=":")
        if named:
            ax.annotate(
                kind,
                (time, 1.0),
                xycoords=("data", "axes fraction"),
                xytext=(2, 2 + 9 * (k % 2)),
                textcoords="offset points",
                fontsize=7,
                color="#555",
            )


def joints_figure(plt, trajectory: schemas.Trajectory, scene: Scene, workcell: Workcell):
    points = trajectory.points
    t = np.array([p.time_from_start for p in points])
    rows = (  # name, values, position limits, rate limits, the limits' lines
        ("position", np.array([p.positions for p in points]), (scene.lower, scene.upper), None),
        ("velocity", np.array([p.velocities for p in points]), None, scene.velocity),
        ("acceleration", np.array([p.accelerations for p in points]), None, scene.acceleration),
    )
    columns = [
        list(range(workcell.arm_slices[arm].start, workcell.arm_slices[arm].stop)) for arm in (0, 1)
    ]
    columns[0] = list(range(workcell.shared_slice.stop)) + columns[0]  # a torso with arm 1
    figure, axes = plt.subplots(3, 2, figsize=(12, 8), sharex=True, layout="constrained")
    starts = [(t[s.start_index], s.type) for s in trajectory.segments]
    for r, (name, values, range_limits, rate_limits) in enumerate(rows):
        lower, upper = range_limits or (None, None)
        shares, shown = _shares(values, lower, upper, rate_limits)
        for c, joints in enumerate(columns):
            ax = axes[r, c]
            for j in joints:
                if shown[j]:
                    ax.plot(t, shares[:, j], linewidth=1.1, label=trajectory.joint_names[j])
            for limit in (0, 1) if r == 0 else (-1, 1):
                ax.axhline(limit, color="black", linewidth=0.9, linestyle="--")
            _segment_marks(ax, starts, named=r == 0)
            ax.set_ylabel(f"{name}\n(share of limit)")
            ax.margins(x=0)
        axes[0, 0].set_title(workcell.arms[0].name, pad=20)
        axes[0, 1].set_title(workcell.arms[1].name, pad=20)
    for ax in axes[2]:
        ax.set_xlabel("time (s)")
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.3), ncol=3, fontsize=7)
    figure.suptitle(
        f"Joints against their limits ({trajectory.mode}, {trajectory.status}); dashed: the "
        "limits, dotted: segment starts"
    )
    return figure


def figures(
    plt, trajectory: schemas.Trajectory, scene: Scene, workcell: Workcell
) -> dict[str, Figure]:
    """The three figures by file name (matplotlib Figures, not yet saved)."""
    q = np.array([p.positions for p in trajectory.points])
    relative = []
    for x in q:
        T1, T2 = workcell.tool_poses(x)
        relative.append(T1.actInv(T2))
    return {
        "relative_path.png": relative_figure(plt, relative, trajectory, scene),
        "world_path.png": world_figure(plt, workcell, q, scene),
        "joints.png": joints_figure(plt, trajectory, scene, workcell),
    }


def plot(
    trajectory: schemas.Trajectory, scene: Scene, workcell: Workcell, directory: Path
) -> list[Path]:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise SystemExit(
            "--plot needs matplotlib: pip install '.[plot]' (from the repository root)"
        ) from None
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for name, figure in figures(plt, trajectory, scene, workcell).items():
        figure.savefig(directory / name, dpi=110)
        plt.close(figure)
        written.append(directory / name)
    return written
