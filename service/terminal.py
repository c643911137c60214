"""Progress bars on standard error for the command-line tools (tandem-plan, tandem-sweep)."""

from __future__ import annotations

import shutil
import sys

from tqdm import tqdm


def terminal_bar(**options) -> tqdm:
    """A tqdm bar on standard error, drawn only when it is a terminal."""
    return tqdm(
        disable=not sys.stderr.isatty(),
        file=sys.stderr,
        # A pseudo-terminal may report 0 x 0, where tqdm draws nothing: shutil falls back.
        ncols=shutil.get_terminal_size().columns,
        nrows=shutil.get_terminal_size().lines,
        **options,
    )
