# The two set-up commands: `make run` (the service on 127.0.0.1:8000) and `make test`.
# Each builds .venv from the hashed lock in requirements/ (`make lock` makes it).
PYTHON ?= python3.11
VENV ?= .venv
HOST ?= 127.0.0.1
PORT ?= 8000
BIN := $(VENV)/bin

.PHONY: run test test-stress bench lock clean wheels-check

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

# uv (its hashed wheels, requirements/uv.txt) installs the locks: it fetches and installs in
# parallel, several times faster than pip.
$(BIN)/uv: requirements/uv.txt | $(BIN)/python
	$(BIN)/python -m pip install --quiet --require-hashes --no-deps -r requirements/uv.txt
	touch $@

# The locks (requirements/*.txt, `make lock`): every package with its version and the hashes
# of its files, for every platform and Python; uv installs exactly them (--require-hashes),
# then the project itself without build isolation (setuptools is in the lock). One stamp per
# lock: the service needs only the runtime one. Each install compiles the step kernels into
# numba's cache (the warm-up plans), so the first start is warm.
# The warm-up prints a line per phase and per kernel it compiles.
WARM_UP := $(BIN)/python -m service.warmup
# --compile-bytecode: as pip does, so that no process compiles the packages' sources again
# at each import (PYTHONDONTWRITEBYTECODE machines never write them back).
UV_PIP := $(BIN)/uv pip install --python $(BIN)/python --no-deps --compile-bytecode
INSTALL_LOCKED = $(UV_PIP) --require-hashes -r $(1) && $(UV_PIP) --no-build-isolation -e .

$(BIN)/.runtime: pyproject.toml requirements/runtime.txt | $(BIN)/uv
	$(call INSTALL_LOCKED,requirements/runtime.txt)
	$(WARM_UP)
	touch $@

$(BIN)/.dev: pyproject.toml requirements/dev.txt | $(BIN)/uv
	$(call INSTALL_LOCKED,requirements/dev.txt)
	$(WARM_UP)
	touch $@ $(BIN)/.runtime

run: $(BIN)/.runtime
	TANDEM_HOST=$(HOST) TANDEM_PORT=$(PORT) $(BIN)/python -m service

# Lint and format (ruff, line length 100), types (mypy, pyproject's files), then the tests;
# the viewer's browser test drives a Chromium that scripts/chromium.sh finds (or installs), and
# the job store's tests start PostgreSQL servers from the bin directory scripts/postgresql.sh
# prints (TANDEM_POSTGRES_BIN; it finds one or installs Debian's).
test: $(BIN)/.dev
	$(BIN)/ruff check solver schemas service
	$(BIN)/ruff format --check solver schemas service
	$(BIN)/mypy
	chromium="$$(scripts/chromium.sh)" && postgres="$$(scripts/postgresql.sh)" && TANDEM_CHROMIUM="$$chromium" TANDEM_POSTGRES_BIN="$$postgres" $(BIN)/python -m pytest -n 3 --dist loadfile --no-loadscope-reorder -p no:randomly

# The test pass as the busiest CI machine would run it: beside a CPU load on both cores
# (STRESS_LOAD busy processes) and in random order (pytest-randomly; the seed is printed first,
# and STRESS_SEED=<seed> repeats an order; default: a new one). STRESS_LOAD=0: random order only.
STRESS_LOAD ?= 2
STRESS_SEED ?= new
test-stress: $(BIN)/.dev
	seed="$(STRESS_SEED)"; [ "$$seed" = new ] && seed="$$(od -An -N4 -tu4 /dev/urandom | tr -d ' ')"; \
	echo "stress: random order --randomly-seed=$$seed (STRESS_SEED=$$seed repeats it)"; \
	chromium="$$(scripts/chromium.sh)" && postgres="$$(scripts/postgresql.sh)" && TANDEM_CHROMIUM="$$chromium" \
		TANDEM_POSTGRES_BIN="$$postgres" scripts/stress.sh $(STRESS_LOAD) \
		$(BIN)/python -m pytest -n 3 --dist loadfile --randomly-seed="$$seed"

bench: $(BIN)/.dev
	$(BIN)/python bench/bench_jacobian.py
	$(BIN)/python bench/bench_plan.py
	$(BIN)/python bench/bench_hqp.py
	$(BIN)/python bench/bench_timing.py
	$(BIN)/python bench/bench_controller.py
	$(BIN)/python bench/bench_whole.py
	$(BIN)/python bench/bench_geometry.py
	$(BIN)/python bench/bench_carry.py
	$(BIN)/python bench/bench_jobs.py
	$(BIN)/python bench/bench_service_load.py
	$(BIN)/python bench/bench_sweep.py
	$(BIN)/python bench/bench_cells.py

# Every runtime wheel the lock pins, on Linux x86-64 and aarch64 and macOS arm64, for CPython
# 3.11, 3.12 and 3.13 (pip download --only-binary=:all: per platform; needs the index).
wheels-check: $(BIN)/.runtime
	$(BIN)/python scripts/wheels_check.py

# Re-resolve both locks from pyproject.toml's ranges with uv (universal: every platform and
# Python the project supports, with hashes), then commit requirements/. LOCK_FLAGS="-c
# requirements/dev.txt" keeps today's pins and only fills in what changed.
UV_VERSION := 0.13.8
LOCK_FLAGS ?=
UV_COMPILE = /tmp/tandem-lock/bin/uv pip compile pyproject.toml requirements/build.in --universal \
	--python-version 3.11 --generate-hashes --quiet $(LOCK_FLAGS)
lock:
	rm -rf /tmp/tandem-lock && $(PYTHON) -m venv /tmp/tandem-lock
	/tmp/tandem-lock/bin/python -m pip install --quiet uv==$(UV_VERSION)
	$(UV_COMPILE) -o requirements/runtime.txt
	$(UV_COMPILE) --all-extras -o requirements/dev.txt
	echo "uv==$(UV_VERSION)" | /tmp/tandem-lock/bin/uv pip compile - --universal --generate-hashes \
		--quiet --no-header -o requirements/uv.txt

clean:
	rm -rf $(VENV)
