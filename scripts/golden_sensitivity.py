"""The goldens' two hand checks (tests/golden.py states the tolerance they bound):

  python scripts/golden_sensitivity.py cpus    the goldens under this CPU's OpenBLAS kernels,
                                               then under Sandybridge's and Prescott's
  python scripts/golden_sensitivity.py gain    the goldens with position_gain changed by 1 %:
                                               they must fail

Each OPENBLAS_CORETYPE is set for its one pytest command only."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PYTEST = [sys.executable, "-m", "pytest", "tests/test_golden.py", "-q", "--tb=line",
          "-p", "no:cacheprovider", "-p", "no:randomly"]


def cpus() -> int:
    failed = 0
    for core in (None, "Sandybridge", "Prescott"):
        env = dict(os.environ)
        if core is not None:
            env["OPENBLAS_CORETYPE"] = core
        print(f"== OPENBLAS_CORETYPE={core or '(as found)'}", flush=True)
        failed |= subprocess.run(PYTEST, cwd=ROOT, env=env).returncode
    return failed


def gain() -> int:
    import pytest

    import solver.planner as planner

    recorded_init = planner.PlannerSettings.__init__

    def init(self, *args, **kwargs):
        recorded_init(self, *args, **kwargs)
        object.__setattr__(self, "position_gain", self.position_gain * 1.01)

    planner.PlannerSettings.__init__ = init
    os.chdir(ROOT)
    code = pytest.main(PYTEST[3:])
    print("the goldens fail, as they must" if code else "THE GOLDENS DID NOT SEE THE CHANGE")
    return 0 if code else 1


if __name__ == "__main__":
    sys.exit({"cpus": cpus, "gain": gain}[sys.argv[1]]())
