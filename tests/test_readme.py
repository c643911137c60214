"""The README works as written: each code block marked `<!-- runnable -->` runs as a newcomer
would run it (against a live service where it calls one, its `.venv/bin/` this test's
interpreter, its files in a scratch directory) and gives what the README says it gives; the
first request's pieces are the shipped example, field for field; and every relative link in
README.md and docs/ names a file that exists, and a heading there where it names one."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

import schemas
from live import ROOT, LiveServer

README = ROOT / "README.md"
RUNNABLE = "<!-- runnable -->"
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.M | re.S)


def _blocks(text: str) -> list[tuple[str, str, bool]]:
    """Each fenced block: (language, body, marked runnable)."""
    return [(match.group(1), match.group(2), text[: match.start()].rstrip().endswith(RUNNABLE))
            for match in FENCE.finditer(text)]


def _as_run_here(command: str, url: str) -> str:
    """The README's command with the service at `url`, the repository's files by their full
    path and `.venv/bin/` this interpreter's directory."""
    command = command.replace("http://127.0.0.1:8000", url)
    command = command.replace(".venv/bin/", f"{Path(sys.executable).parent}/")
    return re.sub(r"(?<![\w/.])examples/", f"{ROOT}/examples/", command)


def _run(command: str, cwd: Path) -> subprocess.CompletedProcess:
    # No pipefail: `| head` closes the pipe early, as it does for the reader
    return subprocess.run(["bash", "-euc", command], cwd=cwd, capture_output=True, text=True,
                          timeout=600)


def _readme_figure(pattern: str) -> str:
    found = re.search(pattern, README.read_text())
    assert found, pattern
    return found.group(1)


def test_every_runnable_block_runs_and_gives_what_the_readme_says(tmp_path):
    blocks = [body for language, body, runnable in _blocks(README.read_text()) if runnable]
    assert len(blocks) == 3, "the README's runnable blocks: the square, the first request, the CLI"
    square, first_request, cli = blocks
    with LiveServer() as server:
        out = _run(_as_run_here(square, server.url), tmp_path)
        assert out.returncode == 0 and '"status": "succeeded"' in out.stdout, out.stdout[:2000] + out.stderr
        out = _run(_as_run_here(first_request, server.url), tmp_path)
        assert out.returncode == 0, out.stderr
    answer = json.loads((tmp_path / "plan.json").read_text())
    assert answer["status"] == "succeeded" and answer["mode"] == "pinv"
    assert len(answer["points"]) == int(_readme_figure(r'"\.\.\. (\d+) points"'))
    assert f'{answer["metrics"]["duration"]:.2f}' == _readme_figure(r'"duration": ([\d.]+)')
    assert [s["end_index"] for s in answer["segments"]] == [
        int(n) for n in re.findall(r'"end_index": (\d+)', README.read_text())]
    out = _run(_as_run_here(cli, ""), tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    assert json.loads((tmp_path / "square.json").read_text())["status"] == "succeeded"
    assert list((tmp_path / "out").glob("*.png")) and (tmp_path / "square.html").stat().st_size > 0


def test_the_first_requests_pieces_are_the_shipped_example():
    example = json.loads((ROOT / "examples" / "approach_screw_two_panda.json").read_text())
    text = README.read_text()
    section = text[text.index("## Your first request"):text.index("Post it:")]
    pieces = [json.loads("{" + body + "}") for language, body, _ in _blocks(section) if language == "json"]
    assert [key for piece in pieces for key in piece] == ["workcell", "start", "tasks"]
    # The README leaves defaults out (zero positions, a unit quaternion's w): the pieces and
    # the file must be the same request once the service has read them
    from_readme = {**example, **{key: value for piece in pieces for key, value in piece.items()}}
    assert schemas.PlanRequest.model_validate(from_readme) == schemas.PlanRequest.model_validate(example)
    assert example["secondary"] == {"joint_limit_avoidance": True, "arm_clearance": 0.0424}
    assert '`"joint_limit_avoidance": true` and `"arm_clearance": 0.0424`' in text
    assert example["mode"] == "pinv" and set(example) == {"workcell", "start", "tasks", "secondary", "mode"}


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces as hyphens."""
    heading = re.sub(r"[`*_]", "", heading.strip().lower())
    return re.sub(r"[^\w\- ]", "", heading).replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    text = FENCE.sub("", path.read_text())
    return {_slug(line.lstrip("#")) for line in text.splitlines() if line.startswith("#")}


MARKDOWN = [README, *sorted((ROOT / "docs").glob("*.md"))]


@pytest.mark.parametrize("page", MARKDOWN, ids=lambda page: str(page.relative_to(ROOT)))
def test_every_relative_link_resolves(page):
    text = FENCE.sub("", page.read_text())
    links = re.findall(r"\]\(([^)\s]+)\)", text) + re.findall(r'src="([^"]+)"', text)
    broken = []
    for link in links:
        if re.match(r"^[a-z]+:", link):  # http:, https:, mailto:
            continue
        target, _, anchor = link.partition("#")
        path = (page.parent / target).resolve() if target else page
        if not path.exists():
            broken.append(link)
        elif anchor and path.suffix == ".md" and anchor not in _anchors(path):
            broken.append(link)
    assert not broken, broken
