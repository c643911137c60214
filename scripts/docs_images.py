"""Redraw the README's pictures under docs/: the viewer on three examples (tandem-plan
--html's page, shot by headless Chromium at mid-trajectory) and the CLI's figures.

    .venv/bin/python scripts/docs_images.py        (needs Chromium: scripts/chromium.sh)
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

from playwright.sync_api import sync_playwright

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
EXAMPLES = ("square_two_ur5", "screw_nut_bolt", "carry_box_two_ur5")
FLAGS = ["--headless=new", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
         "--enable-unsafe-swiftshader", "--disable-background-networking", "--no-first-run"]


def main() -> None:
    chromium = subprocess.run([str(ROOT / "scripts" / "chromium.sh")], capture_output=True,
                              text=True, check=True).stdout.strip()
    DOCS.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory() as work, sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=FLAGS)
        for name in EXAMPLES:
            page_file = Path(work) / f"{name}.html"
            figures = DOCS / "figures" / name
            subprocess.run([sys.executable, "-m", "service.cli", str(ROOT / "examples" / f"{name}.json"),
                            "-o", str(Path(work) / f"{name}.json"), "--html", str(page_file),
                            "--plot", str(figures)], check=True, cwd=ROOT)
            page = browser.new_page(viewport={"width": 1400, "height": 820})
            page.goto(page_file.as_uri())
            page.wait_for_function("window.tandem.ready", timeout=60_000)
            page.evaluate("tandem.seek(tandem.duration * 0.55)")
            page.screenshot(path=str(DOCS / f"viewer_{name}.png"))
            page.close()
            print(f"wrote docs/viewer_{name}.png and docs/figures/{name}/", file=sys.stderr)
        browser.close()


if __name__ == "__main__":
    main()
