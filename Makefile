# respilot: the two commands of the README.
#   make demo   set up (or reuse) .venv, install respilot, run the main job
#   make test   set up (or reuse) .venv, install respilot with its test tools, run every test
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.respilot-installed

.PHONY: demo test lint bench evaluate clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev,learning]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/respilot demo --out build/demo

bench: $(STAMP)
	$(BIN)/respilot bench --json build/bench.json

test: $(STAMP)
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

evaluate: $(STAMP)
	$(BIN)/respilot evaluate workspace --out build/evaluation
	$(BIN)/respilot evaluate qualitative --out build/evaluation/qualitative.png

clean:
	rm -rf $(VENV) build .pytest_cache .mypy_cache .ruff_cache
