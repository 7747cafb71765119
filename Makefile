# planar_robot: two commands on a fresh machine — `make demo` and `make test`.
SHELL := /bin/bash
.DEFAULT_GOAL := help

PY ?= python3.11
VENV := .venv
VPY := $(VENV)/bin/python
STAMP := $(VENV)/.requirements.stamp
# DDS stays on loopback in every run started from here.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
PYTEST_ARGS ?=
# `make test` runs the tests on pytest-xdist workers (each test claims a ROS domain of its
# own, so workers never meet); the ones marked `realtime` (they measure rates or latency on the
# wall clock) run after them, alone, so no other test takes their CPU. WORKERS=0: one process.
# --dist loadgroup: the tests of an xdist_group (test_demo's, sharing one demo run) on one worker.
# 4 workers on 2 cores: many tests wait on the wall clock (discovery, a node's start), so fewer
# leave the CPU idle, and more leave no headroom for the tests' own timing (docs/performance.md).
WORKERS ?= 4
# The test runs start some 290 Python processes (nodes, tools) and five pytest processes.
# With PYTHONDONTWRITEBYTECODE set in the environment, each of them compiles the package's
# and the tests' modules again (docs/performance.md). The test targets unset it: bytecode goes to the usual __pycache__
# folders (git-ignored), as a pip or colcon install of the package would have it. And one
# OpenBLAS thread (unless set), as every tool of the package sets for itself (entry.py).
PYTEST := env -u PYTHONDONTWRITEBYTECODE OPENBLAS_NUM_THREADS=$${OPENBLAS_NUM_THREADS:-1} python -m pytest

.PHONY: help setup build lint test unit integration reliability bench demo clean

help:
	@echo 'make demo    run the lab end to end (bags, figures, report under runs/)'
	@echo 'make test    set up, lint, run every test'
	@echo 'make setup   create .venv, install pinned requirements, build tf2_msgs if missing or outdated, colcon-build the package'
	@echo 'make bench   run the benchmarks in bench/ (figures printed, nothing asserted)'
	@echo 'make reliability  the long reliability suite'

$(VPY):
	@command -v $(PY) >/dev/null || { echo "error: $(PY) not found (CPython 3.11 is required by the ROS Jazzy wheels)"; exit 1; }
	$(PY) -m venv $(VENV)
	touch $(VENV)/COLCON_IGNORE

$(STAMP): requirements.txt requirements-workspace.txt | $(VPY)
	$(VPY) -m pip install --disable-pip-version-check -q -r requirements.txt
	touch $@

setup: $(STAMP)
	@tools/build_tf2_msgs.sh $(VENV)
	flock $(VENV)/.colcon.lock $(VENV)/bin/colcon --log-base build/log build --symlink-install --paths . \
	  --build-base build --install-base install --event-handlers console_direct- console_cohesion- \
	  >/dev/null || { echo 'error: colcon build failed (see build/log)'; exit 1; }
	@tools/write_setup_bash.sh > setup.bash
	@echo 'setup done: `source setup.bash` for ros2-run-style executables on PATH'

lint: setup
	$(VENV)/bin/ruff check $(wildcard planar_robot test bench tools launch) setup.py

test: setup lint
	source setup.bash && { $(PYTEST) -m 'not slow and not realtime' -n $(WORKERS) \
	  --dist loadgroup $(PYTEST_ARGS) test; s=$$?; $(PYTEST) -m 'not slow and realtime' $(PYTEST_ARGS) test \
	  && exit $$s; }

unit: setup
	source setup.bash && $(PYTEST) $(PYTEST_ARGS) test/unit

integration: setup
	source setup.bash && $(PYTEST) $(PYTEST_ARGS) test/integration

reliability: setup
	source setup.bash && $(PYTEST) $(PYTEST_ARGS) -m slow test/reliability

bench: setup
	source setup.bash && for b in bench/bench_*.py; do echo "== $$b"; python $$b || exit 1; done

demo: setup
	source setup.bash && python -m planar_robot.lab.demo

clean:
	rm -rf build install log .pytest_cache setup.bash
	find planar_robot test bench tools launch -name __pycache__ -prune -exec rm -rf {} +
