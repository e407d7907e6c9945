# Quick start targets: each sets up a local .venv (once) and runs its job.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-all lint bench clean certificates docs

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test,ipm]"
	touch $(STAMP)

DOCS_STAMP := $(VENV)/.installed-docs

$(DOCS_STAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet -e ".[test,ipm,docs]"
	touch $(DOCS_STAMP)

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

# the documentation site (Sphinx + sphinx-gallery, offline) into docs/_build/html; warnings are
# errors. DOCS_GALLERY=REGEX executes only the gallery scripts matching REGEX (default: all).
docs: $(DOCS_STAMP)
	rm -rf docs/_build/html
	OPENBLAS_NUM_THREADS=1 MPLBACKEND=Agg $(if $(DOCS_GALLERY),LMICOOP_DOCS_GALLERY='$(DOCS_GALLERY)') \
	  $(BIN)/python -m sphinx -b html -W --keep-going -q docs docs/_build/html
	@echo "site: docs/_build/html/index.html"

clean:
	rm -rf out .pytest_cache docs/_build docs/api docs/gallery examples/gallery/out

certificates: $(STAMP)
	$(BIN)/python -m lmicoop.corp.thesis
