# Two commands: `make demo` (set up, then run the main job) and `make test` (set up, then the tests;
# `make test-fast` skips the slow ones).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install demo test test-fast lint bench clean

install: $(STAMP)

# The stamp is redone only when the project's metadata changes, so a second `make` is quick.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	# The CPU wheel first: an unpinned torch would pull a CUDA build of several GB.
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e '.[test,dev,gym,ray]'
	# Cache the command line's option tables, so every --help answers at once.
	$(BIN)/python -m tactile_rl.trainers.cli_cache
	touch $(STAMP)

demo: install
	$(BIN)/tactile-rl demo

# The tests run on parallel pytest-xdist workers (WORKERS=auto: one per core; WORKERS=0 runs
# them in this process). Tests that share an expensive module fixture are grouped onto one
# worker (pytest.mark.xdist_group), the others are spread over the workers as they free up.
WORKERS ?= auto
PYTEST := $(BIN)/python -m pytest --numprocesses $(WORKERS) --dist loadgroup --durations=15

test: install
	$(PYTEST)

# The edit-test loop: every test but those marked slow (which `make test` and CI still run).
test-fast: install
	$(PYTEST) -m "not slow"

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
