# The few commands people run. Every target creates .venv (Python 3.11) and installs the project first.
#
#   make run    install, then run the main job (`teseo run`; pass flags with ARGS="--trials 5 --inproc")
#   make test   install, then `make check` and the test suite (what CI runs)
#   make check  install, then lint (ruff), the import contracts (lint-imports) and the type check (mypy)
#   make bench  install, then run every benchmark script in bench/
#   make docs   regenerate docs/messages.md from the message models
#
# pybullet publishes Linux x86-64 wheels for CPython 3.11 only; with another Python pip compiles it from
# source, which takes many minutes. Override with `make PYTHON=python3.12 ...` if you accept that.

PYTHON ?= python3.11
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
ARGS ?=

.PHONY: run test check bench docs schemas install clean

install: $(STAMP)

$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null 2>&1 || { \
	  echo "$(PYTHON) not found. Install CPython 3.11 (pybullet has wheels for 3.11 only on Linux x86-64)," \
	       "or run e.g. 'make PYTHON=python3.12 $(MAKECMDGOALS)' and let pip compile pybullet (many minutes)."; \
	  exit 1; }
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,dev]'
	@touch $(STAMP)

run: $(STAMP)
	$(BIN)/teseo run $(ARGS)

test: check
	$(BIN)/pytest -q

check: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/lint-imports
	$(BIN)/mypy

bench: $(STAMP)
	@for script in bench/bench_*.py; do echo "== $$script"; $(BIN)/python $$script || exit 1; done

docs: $(STAMP)
	$(BIN)/python -m schemas.catalogue > docs/messages.md

schemas: $(STAMP)
	$(BIN)/python -m schemas.catalogue --jsonschema build/jsonschema

clean:
	rm -rf build .pytest_cache .ruff_cache .hypothesis
	find . -name __pycache__ -not -path './$(VENV)/*' -prune -exec rm -rf {} +
