"""What the workers' fork server (service.runner) imports before it forks any worker: the
solver, with its compiled kernels loaded (the install's record of them, else the warm-up
plans), so each worker starts warm instead of loading them again."""

import gc

from .warmup import warm_start

warm_start()
gc.collect()
gc.freeze()  # the workers it forks collect only what they build themselves
