# slippipe: set-up and common jobs. Everything runs inside a local virtual environment (.venv).
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp

.PHONY: demo test test-all bench clean-venv

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

## demo: install, then ingest the bundled sample trials in raw/ into processed/
demo: $(STAMP)
	$(BIN)/slippipe ingest raw/ -o processed/ --force
	$(BIN)/slippipe info processed/sub-btk01/ses-01/sub-btk01_ses-01_task-walk_run-01_desc-slippipe_trial.h5

## test: install, then run the default test suite (slow tests excluded)
test: $(STAMP)
	$(BIN)/python -m pytest -m "not slow" -q

## test-all: every test, slow ones included
test-all: $(STAMP)
	$(BIN)/python -m pytest -q

## bench: speed figures as ratios against baselines measured in the same run
bench: $(STAMP)
	$(BIN)/python benchmarks/bench_ingest.py
	@for b in benchmarks/bench_*.py; do [ "$$b" = benchmarks/bench_ingest.py ] || $(BIN)/python $$b; done

clean-venv:
	rm -rf $(VENV)
