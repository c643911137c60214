"""What the workers' fork server (service.runner) imports before it forks any worker: the
solver, with its compiled kernels loaded (the install's record of them, else the warm-up
plans), so each worker starts warm instead of loading them again."""

import gc
import os
import time

from .warmup import warm_start

# Tests only: the warm-up waits while this file exists, so that a test can hold a start at
# "still warming up" for as long as it needs, whatever the machine's speed.
_HOLD = os.environ.get("TANDEM_TEST_HOLD_START")
while _HOLD and os.path.exists(_HOLD):
    time.sleep(0.02)
warm_start()
gc.collect()
gc.freeze()  # the workers it forks collect only what they build themselves
