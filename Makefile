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
	$(BIN)/python -m pip install --quiet -e '.[test,dev,gym,ray,docs]'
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

# mypy checks the installed layout (envs/ as tactile_rl/envs, trainers/ as tactile_rl/trainers,
# as pyproject.toml's package-dir maps them), here a tree of symbolic links to the sources.
TYPECHECK := build/typecheck
lint: install
	$(BIN)/ruff check .
	rm -rf $(TYPECHECK) && mkdir -p $(TYPECHECK)
	cp -rs $(CURDIR)/tactile_rl $(TYPECHECK)/tactile_rl
	cp -rs $(CURDIR)/envs $(TYPECHECK)/tactile_rl/envs
	cp -rs $(CURDIR)/trainers $(TYPECHECK)/tactile_rl/trainers
	cp -rs $(CURDIR)/benchmarks $(TYPECHECK)/benchmarks
	cd $(TYPECHECK) && $(CURDIR)/$(BIN)/mypy --config-file $(CURDIR)/pyproject.toml \
		tactile_rl benchmarks

# The docs site with its API reference, into site/; --strict fails on a broken link or anchor,
# a page missing from the nav, or an API object the docstrings' loader cannot find.
.PHONY: docs
docs: install
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

# Each benchmark writes its figures to benchmarks/results/<script>.json; the report then
# regenerates docs/benchmarks.md from them. cli.py exits 1 when a form misses its 1 s (its
# record says which); the `-` lets the rest run all the same.
bench: install
	$(BIN)/python benchmarks/lspi.py
	$(BIN)/python benchmarks/agent.py
	$(BIN)/python benchmarks/signal_pipeline.py
	$(BIN)/python benchmarks/finger_sim.py
	$(BIN)/python benchmarks/update.py
	$(BIN)/python benchmarks/hardware.py 60
	$(BIN)/python benchmarks/fig5.py
	$(BIN)/python benchmarks/fig5_parts.py
	$(BIN)/python benchmarks/scaling.py --large --solver --taxi
	-$(BIN)/python benchmarks/cli.py
	$(BIN)/python benchmarks/sweep.py
	$(BIN)/python benchmarks/foreign_env.py
	$(BIN)/python benchmarks/report.py

clean:
	rm -rf $(VENV) build *.egg-info site
