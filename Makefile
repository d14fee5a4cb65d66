# slippipe: set-up and common jobs. Everything runs inside a local virtual environment (.venv).
# `make demo` installs only what the pipeline needs (`pip install -e .`); `make test` adds the test extras
# (pytest, hypothesis, OpenSim, Dask, pyarrow, selenium...: `.[test]`). README: "Set-up".
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
# one stamp per installation: the main job's, and the test suite's (which includes it)
MAIN_STAMP := $(VENV)/.installed-main
STAMP      := $(VENV)/.installed-test
EXTRAS ?= test

.PHONY: demo test test-all test-variations check-determinism fuzz bench clean-venv install

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(MAIN_STAMP): pyproject.toml | $(VENV)/bin/python
	$(BIN)/python -m pip install --quiet -e .
	touch $(MAIN_STAMP)

$(STAMP): pyproject.toml | $(VENV)/bin/python
	$(BIN)/python -m pip install --quiet -e '.[$(EXTRAS)]'
	touch $(STAMP) $(MAIN_STAMP)

## install: the pipeline only (no test extras): pip install -e .
install: $(MAIN_STAMP)

## demo: install the pipeline only, then ingest -> validate -> report on the bundled sample trials in raw/,
## JOBS trials at a time (default 1: on 2 cores, 2 workers were no faster on these 9 trials, measured)
JOBS ?= 1
demo: $(MAIN_STAMP)
	$(BIN)/slippipe ingest raw/ -o processed/ --force --jobs $(JOBS)
	$(BIN)/slippipe validate processed/ --force --jobs $(JOBS)
	$(BIN)/slippipe report processed/ -o reports/ --force --jobs $(JOBS)
	@echo "report: $(CURDIR)/reports/index.html"

## test: install, then run the default test suite (slow tests excluded) in TEST_JOBS pytest-xdist worker
## processes (default 2, the CI machine's cores; TEST_JOBS=0: in this process, as `make test-all` runs).
## --dist loadfile keeps each file's tests in one worker, so a module's fixtures (ingests, orbits) run once
TEST_JOBS ?= 2
PYTEST := $(BIN)/python -m pytest -n $(TEST_JOBS) --dist loadfile
test: $(STAMP)
	$(PYTEST) -m "not slow" -q

## test-variations: the default suite with 1 and 4 BLAS/OpenMP threads and other hash seeds, and the
## model tests with numba's JIT off (the same answers on every machine)
test-variations: $(STAMP)
	OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 NUMBA_NUM_THREADS=1 PYTHONHASHSEED=0 \
		$(PYTEST) -m "not slow" -q
	OMP_NUM_THREADS=4 OPENBLAS_NUM_THREADS=4 MKL_NUM_THREADS=4 NUMBA_NUM_THREADS=2 PYTHONHASHSEED=4242 \
		$(PYTEST) -m "not slow" -q
	NUMBA_DISABLE_JIT=1 PYTHONHASHSEED=7 $(PYTEST) -m "not slow" -q \
		tests/test_model_dynamics.py tests/test_model_energy.py tests/test_model_impact.py \
		tests/test_model_kinematics.py tests/test_model_contact.py tests/test_model_oracle.py tests/test_hybrid.py \
		tests/test_hzd_kernels.py tests/test_qp_kernel.py

## check-determinism: ingest + validate of the sample trials twice, with other hash seeds: every group's
## content digest must be identical (tools/digests.py), over at least 7 trial files
check-determinism: $(MAIN_STAMP)
	@d=$$(mktemp -d); set -e; \
	for run in a:1 b:98765; do n=$${run%%:*}; seed=$${run#*:}; \
		PYTHONHASHSEED=$$seed $(BIN)/slippipe ingest raw/ -o $$d/$$n --no-progress >/dev/null || true; \
		PYTHONHASHSEED=$$seed $(BIN)/slippipe validate $$d/$$n --no-progress >/dev/null || true; \
	done; \
	$(BIN)/python tools/digests.py $$d/a $$d/b --min-files 7; rm -rf $$d

## test-all: every test, slow ones included
test-all: $(STAMP)
	$(BIN)/python -m pytest -q

## fuzz: the long fuzz profile (>= 2,000 mutated inputs)
fuzz: $(STAMP)
	SLIPPIPE_FUZZ=long $(BIN)/python -m pytest tests/fuzz -q -s

## bench: issue 28's goals as ratios against baselines measured in the same run, each with its noise and
## PASS/FAIL (exit 1 when one misses by more than its noise or regresses); BENCH_ARGS=--quick for raw/ only.
## The other benchmarks (bench_model, bench_hzd, bench_events...): python benchmarks/<name>.py
bench: $(MAIN_STAMP)
	$(BIN)/python benchmarks/goals.py $(BENCH_ARGS)

clean-venv:
	rm -rf $(VENV)
