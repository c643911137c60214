"""The distribution as pip installed it: our own name (`tandem` on PyPI is another project),
the Apache-2.0 licence in its metadata with the licence and notice files, and the console
scripts the README uses."""

from __future__ import annotations

import importlib.metadata

from live import ROOT


def test_the_installed_distribution_is_tandem_motion_under_apache_2():
    metadata = importlib.metadata.metadata("tandem-motion")
    assert metadata["Name"] == "tandem-motion"
    assert metadata["License-Expression"] == "Apache-2.0"
    assert set(metadata.get_all("License-File") or []) == {"LICENSE", "NOTICE"}
    assert (ROOT / "LICENSE").read_text().split()[:4] == ["Apache", "License", "Version", "2.0,"]
    scripts = {entry.name for entry in importlib.metadata.entry_points(group="console_scripts")
               if entry.value.startswith("service.")}
    assert scripts == {"tandem-plan", "tandem-sweep"}
