# slippipe: set-up and common jobs. Everything runs inside a local virtual environment (.venv).
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
EXTRAS ?= test

.PHONY: demo test test-all fuzz bench clean-venv

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[$(EXTRAS)]'
	touch $(STAMP)

## demo: install, then ingest -> validate -> report on the bundled sample trials in raw/
demo: $(STAMP)
	$(BIN)/slippipe ingest raw/ -o processed/ --force
	$(BIN)/slippipe validate processed/ --force
	$(BIN)/slippipe report processed/ -o reports/
	@echo "report: $(CURDIR)/reports/index.html"

## test: install, then run the default test suite (slow tests excluded)
test: $(STAMP)
	$(BIN)/python -m pytest -m "not slow" -q

## test-all: every test, slow ones included
test-all: $(STAMP)
	$(BIN)/python -m pytest -q

## fuzz: the long fuzz profile (>= 2,000 mutated inputs)
fuzz: $(STAMP)
	SLIPPIPE_FUZZ=long $(BIN)/python -m pytest tests/fuzz -q -s

## bench: speed figures as ratios against baselines measured in the same run
bench: $(STAMP)
	@for b in benchmarks/bench_*.py; do $(BIN)/python $$b || exit 1; done

clean-venv:
	rm -rf $(VENV)
