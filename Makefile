# Quick start: `make demo` and `make test` (each sets up .venv first when needed).
SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: setup demo test test-fast lint bench bench-accuracy bags render clean help

help:
	@echo "make demo   - set up if needed, run bubble_demo on the default scene (writes out/demo.rrd)"
	@echo "make test   - set up if needed, run the whole test suite"
	@echo "make lint   - ruff and mypy, as tests/test_lint.py runs them (part of make test)"
	@echo "make bench  - print the film, input and scene-survey benchmarks"
	@echo "make bench-accuracy - error vs CPU time against the closed forms; rewrites docs/accuracy.md, README block, plots"
	@echo "make bags   - regenerate the recordings in bags/"
	@echo "make render - simulate the paper scenes at full particle count, draw docs/img/scenes/ (~half an hour)"

setup:
	@bash scripts/setup_env.sh

demo: setup
	$(VENV)/bin/bubble_demo

test: setup
	$(PY) -m pytest -q tests

test-fast: setup
	$(PY) -m pytest -q -m "not slow" tests

lint: setup
	$(PY) -m pytest -q tests/test_lint.py

bench: setup
	$(PY) -m pip install --quiet -r requirements-bench.txt
	$(VENV)/bin/bench_film
	$(VENV)/bin/bench_input
	$(VENV)/bin/bubble_scene_survey

bench-accuracy: setup
	NUMBA_NUM_THREADS=1 $(PY) -m bubble_ros.apps.bench_accuracy --write-doc

bags: setup
	$(VENV)/bin/bubble_make_bags

render: setup
	NUMBA_NUM_THREADS=1 nice $(VENV)/bin/bubble_render

clean:
	rm -rf build out .pytest_cache
