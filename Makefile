# Quick start targets: each sets up a local .venv (once) and runs its job.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-all lint bench clean certificates

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/lmicoop example ch2 --out out/ch2

test: $(STAMP)
	OPENBLAS_NUM_THREADS=1 $(BIN)/python -m pytest -q --durations=20

test-all: $(STAMP)  # also the slow end-to-end tests (every `lmicoop example`)
	OPENBLAS_NUM_THREADS=1 $(BIN)/python -m pytest -q --run-slow

lint: $(STAMP)
	$(BIN)/ruff check lmicoop tests bench examples

bench: $(STAMP)
	$(BIN)/python bench/bench_verify.py

clean:
	rm -rf out .pytest_cache

certificates: $(STAMP)
	$(BIN)/python -m lmicoop.corp.thesis
