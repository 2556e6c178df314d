# Two commands: `make demo` (set up, then run the main job) and `make test` (set up, then the tests).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install demo test lint bench clean

install: $(STAMP)

# The stamp is redone only when the project's metadata changes, so a second `make` is quick.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	# The CPU wheel first: an unpinned torch would pull a CUDA build of several GB.
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e '.[test,dev,gym,ray]'
	touch $(STAMP)

demo: install
	$(BIN)/tactile-rl demo

test: install
	$(BIN)/python -m pytest

lint: install
	$(BIN)/ruff check .
	$(BIN)/mypy

bench: install
	$(BIN)/python benchmarks/lspi.py
	$(BIN)/python benchmarks/agent.py
	$(BIN)/python benchmarks/signal_pipeline.py
	$(BIN)/python benchmarks/finger_sim.py
	$(BIN)/python benchmarks/update.py
	$(BIN)/python benchmarks/hardware.py 60
	$(BIN)/python benchmarks/fig5.py
	$(BIN)/python benchmarks/fig5_parts.py
	$(BIN)/python benchmarks/cli.py
	$(BIN)/python benchmarks/sweep.py

clean:
	rm -rf $(VENV) build *.egg-info
