"""tandem-plan: its progress bar shows on a terminal (a pseudo-terminal here) and stays off
otherwise; --plot's figures keep their legends off the data (legend boxes against every
axes box, in the drawn figure) and show what they claim; --html writes a page that embeds
its scene (the browser test opens one)."""

from __future__ import annotations

import json
import os
import pty
import subprocess
import sys
from pathlib import Path

import matplotlib
import numpy as np
import pytest

import schemas
from planning import EXAMPLES, example, run
from service.figures import figures
from solver.convert import workcell_from_schema
from solver.scene import build_scene
from schemas.scene import SceneRequest

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def _cli(args: list[str], terminal: bool, cwd: Path) -> str:
    """The CLI's standard error, through a pseudo-terminal or a pipe."""
    command = [sys.executable, "-m", "service.cli", *args]
    env = {**os.environ, "PYTHONPATH": str(ROOT), "COLUMNS": "120"}
    if not terminal:
        return subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True,
                              timeout=300).stderr
    leader, follower = pty.openpty()
    process = subprocess.Popen(command, cwd=cwd, env=env, stdout=subprocess.DEVNULL,
                               stderr=follower, stdin=subprocess.DEVNULL)
    os.close(follower)
    chunks = []
    while True:
        try:
            chunk = os.read(leader, 4096)
        except OSError:  # the child closed its end
            break
        if not chunk:
            break
        chunks.append(chunk)
    process.wait(timeout=300)
    os.close(leader)
    return b"".join(chunks).decode(errors="replace")


def test_the_progress_bar_shows_on_a_terminal_only(tmp_path):
    # The screw sampled at 2 ms: over a second of planning, past the bar's half-second delay.
    request = {**example("screw_nut_bolt"), "timing": {"sample_period": 0.002}}
    (tmp_path / "screw.json").write_text(json.dumps(request))
    args = ["screw.json", "-o", "out.json"]
    shown = _cli(args, terminal=True, cwd=tmp_path)
    assert "2/2 tasks" in shown and "steps" in shown, shown[-2000:]
    assert "succeeded" in shown
    piped = _cli(args, terminal=False, cwd=tmp_path)
    assert "tasks" not in piped and "succeeded" in piped


@pytest.mark.parametrize("name", ["screw_nut_bolt", "square_two_ur5"])
def test_figures_keep_legends_off_the_data(name):
    body = example(name)
    trajectory = run(body)
    scene = build_scene(SceneRequest.model_validate(
        {"request": body, "trajectory": json.loads(trajectory.model_dump_json())}))
    workcell = workcell_from_schema(schemas.Workcell.model_validate(body["workcell"]))
    drawn = figures(plt, trajectory, scene, workcell)
    assert set(drawn) == {"relative_path.png", "world_path.png", "joints.png"}
    for file, figure in drawn.items():
        figure.canvas.draw()
        renderer = figure.canvas.get_renderer()
        legends = list(figure.legends) + [ax.get_legend() for ax in figure.axes if ax.get_legend()]
        assert legends, file
        for legend in legends:
            box = legend.get_window_extent(renderer)
            for ax in figure.axes:
                assert not box.overlaps(ax.get_window_extent(renderer)), (file, ax.get_title())
        plt.close(figure)
    # fig. 4 beside the screw: a second panel on the screw's own scale, its x axis traced.
    relative = drawn["relative_path.png"]
    assert len(relative.axes) == (2 if name == "screw_nut_bolt" else 1)
    # joints.png: three rows (position, velocity, acceleration) by two arms, every curve a
    # share of its limit: within [-1, 1] (the plan keeps its limits).
    joints = drawn["joints.png"]
    assert len(joints.axes) == 6
    for ax in joints.axes[2:]:
        for line in ax.get_lines():
            y = np.asarray(line.get_ydata(), dtype=float)
            assert np.all(np.abs(y) <= 1.0 + 1e-6), ax.get_ylabel()


def test_html_embeds_the_scene(tmp_path):
    (tmp_path / "square.json").write_text((EXAMPLES / "square_two_ur5.json").read_text())
    _cli(["square.json", "-o", "out.json", "--html", "square.html"], terminal=False, cwd=tmp_path)
    page = (tmp_path / "square.html").read_text()
    assert "window.TANDEM_EMBEDDED" in page and "viewer/assets/" not in page
    assert "data:application/octet-stream;base64," in page  # the meshes inline
