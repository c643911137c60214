"""What the workers' fork server (service.runner) imports before it forks any worker: the
solver, with its compiled kernels loaded and run once by the warm-up plans, so each worker
starts warm instead of loading them again."""

from .warmup import warm_up

warm_up()
