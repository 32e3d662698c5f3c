# respilot: the two commands of the README.
#   make demo   set up (or reuse) .venv, install respilot, run the main job
#   make test   set up (or reuse) .venv, install respilot with its test tools, run every test
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.respilot-installed

TRACK_VENV ?= .venv-track
TRACK_STAMP := $(TRACK_VENV)/.respilot-track-installed

.PHONY: demo test lint bench evaluate clean track-env

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev,learning]"
	touch $(STAMP)

# The camera tracker's own environment (MediaPipe 0.10.21 needs numpy<2 and protobuf<5; respilot needs numpy>=2).
# mediapipe goes in without its declared dependencies: requirements-track.txt lists the ones its hand tracking
# imports, with the headless OpenCV in place of the GUI build it names (no libGL needed).
$(TRACK_STAMP): requirements-track.txt
	test -x $(TRACK_VENV)/bin/python || $(PYTHON) -m venv $(TRACK_VENV)
	$(TRACK_VENV)/bin/python -m pip install --quiet --upgrade pip
	$(TRACK_VENV)/bin/python -m pip install --quiet -r requirements-track.txt
	$(TRACK_VENV)/bin/python -m pip install --quiet --no-deps mediapipe==0.10.21
	$(TRACK_VENV)/bin/python -c "import cv2, mediapipe; mediapipe.solutions.hands.Hands(max_num_hands=1).close()"
	touch $(TRACK_STAMP)

track-env: $(TRACK_STAMP)

demo: $(STAMP)
	$(BIN)/respilot demo --out build/demo

bench: $(STAMP)
	$(BIN)/respilot bench --json build/bench.json

test: $(STAMP) $(TRACK_STAMP)
	$(BIN)/python -m pytest -q -n 2

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

evaluate: $(STAMP)
	$(BIN)/respilot evaluate workspace --out build/evaluation
	$(BIN)/respilot evaluate qualitative --out build/evaluation/qualitative.png

clean:
	rm -rf $(VENV) $(TRACK_VENV) build .pytest_cache .mypy_cache .ruff_cache
