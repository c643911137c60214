"""The sweep's feasibility / margin map over its first two varied axes, one panel per mode:
a cell is coloured by its clearance margin (min_distance, the least of the min distances)
where its plans succeeded, grey where none did, and labelled with what failed. With more than
two axes, a cell gathers the variants over the others: 'k/n' succeeded, the least margin.

As a PNG (matplotlib) and as a page whose cells open their variant in the viewer."""

from __future__ import annotations

import html
import json
import urllib.parse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from .spec import Sweep

SHORT = {  # what failed, short enough for a cell
    "start_collision": "start c.",
    "start_limits": "start l.",
    "unreachable": "reach",
    "stalled": "stall",
    "tracking": "track",
    "joint_limits": "limits",
    "collision": "coll.",
    "infeasible": "infeas.",
    "timing": "timing",
    "numerical": "num.",
    "step_limit": "steps",
    "deadline": "time",
    "rejected": "422",
    "error": "error",
}
FAILED_GREY = "#c8c8c8"


@dataclass
class Cell:
    rows: list[dict[str, Any]] = field(default_factory=list)

    @property
    def succeeded(self) -> list[dict[str, Any]]:
        return [row for row in self.rows if row["status"] == "succeeded"]

    @property
    def margin(self) -> float | None:
        margins = [r["min_distance"] for r in self.succeeded if r["min_distance"] is not None]
        return min(margins) if margins else None

    def label(self) -> str:
        if len(self.rows) > 1:
            return f"{len(self.succeeded)}/{len(self.rows)}"
        if self.succeeded:
            return "" if self.margin is None else f"{self.margin * 1000:.0f}"
        row = self.rows[0] if self.rows else {}
        kind = row.get("failure_kind") or row.get("status", "")
        return SHORT.get(kind, kind)


def _grid(table: pa.Table, sweep: Sweep) -> dict[str, list[list[Cell]]]:
    """mode -> cells[i][j] over the first axis (i) and the second (j, or one column)."""
    first = sweep.axis_values[0]
    second = sweep.axis_values[1] if len(sweep.axis_values) > 1 else (None,)
    grids = {mode: [[Cell() for _ in second] for _ in first] for mode in sweep.modes}
    per_mode = len(sweep.modes)
    inner = int(np.prod([len(v) for v in sweep.axis_values[2:]], dtype=int)) * per_mode
    rest = len(second) * inner
    for row in table.to_pylist():
        index = row["variant"]
        i, j = index // rest, (index % rest) // inner
        grids[row["mode"]][i][j].rows.append(row)
    return grids


def _tick(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.3g}"
    text = json.dumps(value)
    return text if len(text) <= 12 else text[:11] + "…"


def _margin_scale(grids: dict[str, list[list[Cell]]]) -> tuple[float, float]:
    margins = [c.margin for g in grids.values() for line in g for c in line if c.margin is not None]
    if not margins:
        return 0.0, 1.0
    lo, hi = min(margins), max(margins)
    return lo, hi if hi > lo else lo + 1e-3


def _counts(grid: list[list[Cell]]) -> str:
    cells = [cell for line in grid for cell in line]
    return f"{sum(len(c.succeeded) for c in cells)} of {sum(len(c.rows) for c in cells)} succeeded"


def _draw_panel(axes, grid: list[list[Cell]], sweep: Sweep, cmap, scale: tuple[float, float]):
    lo, hi = scale
    margins = [[np.nan if c.margin is None else c.margin * 1000 for c in line] for line in grid]
    axes.set_facecolor(FAILED_GREY)
    image = axes.imshow(
        np.array(margins).T,
        origin="lower",
        cmap=cmap,
        vmin=lo * 1000,
        vmax=hi * 1000,
        aspect="auto",
    )
    for i, line in enumerate(grid):
        for j, cell in enumerate(line):
            dark = cell.margin is not None and cell.margin <= (lo + hi) / 2
            axes.text(
                i,
                j,
                cell.label(),
                ha="center",
                va="center",
                fontsize=6.5,
                color="white" if dark else "black",
            )
    first = sweep.axis_values[0]
    axes.set_xticks(range(len(first)), [_tick(v) for v in first], rotation=45, fontsize=7)
    axes.set_xlabel(sweep.paths[0])
    if len(sweep.axis_values) > 1:
        second = sweep.axis_values[1]
        axes.set_yticks(range(len(second)), [_tick(v) for v in second], fontsize=7)
        axes.set_ylabel(sweep.paths[1])
    else:
        axes.set_yticks([])
    return image


def write_map(table: pa.Table, sweep: Sweep, path: Path) -> None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise SystemExit(
            "--map needs matplotlib: pip install '.[sweep]' (from the repository root)"
        ) from None
    grids = _grid(table, sweep)
    scale = _margin_scale(grids)
    figure, panels = plt.subplots(
        1, len(grids), figsize=(1.2 + 4.6 * len(grids), 4.4), squeeze=False, layout="constrained"
    )
    for axes, (mode, grid) in zip(panels[0], grids.items()):
        image = _draw_panel(axes, grid, sweep, plt.get_cmap("viridis"), scale)
        axes.set_title(f"{mode}: {_counts(grid)}")
    label = "clearance margin (min distance), mm; grey: failed"
    figure.colorbar(image, ax=panels[0].tolist(), label=label)
    figure.savefig(path, dpi=110)
    plt.close(figure)


MAX_LINKED_CELLS = 2_500  # cells whose variant the page carries (a request is a few kB)
VIEWER = "http://127.0.0.1:8000/viewer"


def _hex(cmap, fraction: float) -> str:
    red, green, blue, _ = cmap(min(max(fraction, 0.0), 1.0))
    return f"#{int(red * 255):02x}{int(green * 255):02x}{int(blue * 255):02x}"


def _cell_title(cell: Cell, sweep: Sweep) -> str:
    lines = []
    for row in cell.rows[:20]:
        values = ", ".join(f"{p} = {_tick(row[p])}" for p in sweep.paths)
        margin = (
            "" if row["min_distance"] is None else f", margin {row['min_distance'] * 1000:.1f} mm"
        )
        why = f": {row['reason']}" if row["reason"] else ""
        lines.append(f"#{row['variant']} {values}: {row['status']}{margin}{why}")
    return "\n".join(lines)


def _link(cell: Cell, sweep: Sweep, viewer: str, linked: bool) -> str:
    if not linked or not cell.rows:
        return ""
    request = sweep.request(sweep.variant(cell.rows[0]["variant"]))
    fragment = urllib.parse.quote(json.dumps(request, separators=(",", ":")))
    return f"{viewer}#request={fragment}"


def _page_cell(cell: Cell, sweep: Sweep, colour: str, href: str) -> str:
    text = html.escape(cell.label()) or "&#8203;"
    inner = f'<a href="{html.escape(href)}" target="_blank">{text}</a>' if href else text
    title = html.escape(_cell_title(cell, sweep))
    return f'<td style="{colour}" title="{title}">{inner}</td>'


def _page_panel(mode: str, grid: list[list[Cell]], sweep: Sweep, colour, link) -> str:
    lines = []
    for j in reversed(range(len(grid[0]))):  # the second axis upwards, as on the PNG
        tick = _tick(sweep.axis_values[1][j]) if len(sweep.axis_values) > 1 else ""
        cells = "".join(_page_cell(line[j], sweep, colour(line[j]), link(line[j])) for line in grid)
        lines.append(f"<tr><th>{html.escape(tick)}</th>{cells}</tr>")
    ticks = "".join(f"<th>{html.escape(_tick(v))}</th>" for v in sweep.axis_values[0])
    axes = "; y: ".join(html.escape(p) for p in sweep.paths[:2])
    return (
        f"<section><h2>{mode}: {_counts(grid)}</h2><table><tbody>{''.join(lines)}</tbody>"
        f"<tfoot><tr><th></th>{ticks}</tr></tfoot></table><p>x: {axes}</p></section>"
    )


def write_map_page(table: pa.Table, sweep: Sweep, path: Path, viewer: str = VIEWER) -> None:
    """The map as one HTML page: hover a cell for its variants, click it to plan its (first)
    variant in the viewer (the request rides in the link's fragment, never to a server)."""
    import matplotlib

    grids = _grid(table, sweep)
    lo, hi = _margin_scale(grids)
    cmap = matplotlib.colormaps["viridis"]
    linked = sum(len(line) for grid in grids.values() for line in grid) <= MAX_LINKED_CELLS

    def colour(cell: Cell) -> str:
        if cell.margin is None:
            return f"background:{FAILED_GREY}"
        fraction = (cell.margin - lo) / (hi - lo)
        return f"background:{_hex(cmap, fraction)};color:{'#000' if fraction > 0.5 else '#fff'}"

    def link(cell: Cell) -> str:
        return _link(cell, sweep, viewer, linked)

    panels = "".join(_page_panel(mode, grid, sweep, colour, link) for mode, grid in grids.items())
    shades = {"low": _hex(cmap, 0.0), "mid": _hex(cmap, 0.5), "high": _hex(cmap, 1.0)}
    path.write_text(
        _PAGE.format(
            count=sweep.count, lo=lo * 1000, hi=hi * 1000, panels=panels, grey=FAILED_GREY, **shades
        )
    )


_PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>Tandem sweep: {count} variants</title>
<style>
body {{ font: 14px system-ui, sans-serif; margin: 1.5em; color: #222; }}
main {{ display: flex; gap: 2em; flex-wrap: wrap; }}
table {{ border-collapse: collapse; }}
td {{ width: 2.6em; height: 1.8em; text-align: center; font-size: 11px; border: 1px solid #fff; }}
td a {{ color: inherit; text-decoration: none; display: block; }}
th {{ font-weight: normal; font-size: 11px; padding: 0 .4em; }}
.scale {{ display: inline-block; width: 12em; height: 1em; vertical-align: middle;
  background: linear-gradient(to right, {low}, {mid}, {high}); }}
.grey {{ display: inline-block; width: 1em; height: 1em; background: {grey};
  vertical-align: middle; }}
</style></head><body>
<h1>Tandem sweep: {count} variants</h1>
<p>Clearance margin (min distance) {lo:.1f} mm <span class="scale"></span> {hi:.1f} mm;
<span class="grey"></span> failed (what failed is written in the cell). Hover a cell for its
variants; click it to plan it in the viewer (the service must be running).</p>
<main>{panels}</main>
</body></html>
"""
