# DDG Physics — the two commands the README promises:
#   make demo   build, install into an isolated Blender, run sample_scenes/ headless -> out/
#   make test   build, then pytest (solver + Blender 4.5 tests, then Blender 5.3 tests)
# Both are idempotent: virtual environments and downloaded wheels are reused
# (wheel cache: $(DDG_CACHE), keyed by the pinned requirement files).

SHELL := /bin/bash
PYTHON311 ?= $(firstword $(shell command -v python3.11) $(wildcard $(HOME)/.pyenv/versions/3.11*/bin/python3.11) python3)
PYTHON313 ?= $(firstword $(wildcard $(HOME)/.pyenv/versions/3.13*/bin/python3.13) $(shell command -v python3.13))
DDG_CACHE ?= $(HOME)/.cache/ddg_physics
export DDG_CACHE

VENV := .venv
VENV313 := .venv313
VENV50 := .venv50
PY := $(VENV)/bin/python
PY313 := $(VENV313)/bin/python

.PHONY: all venv venv313 venv50 wheels build test test-solvers test-blender test-blender-5 demo clean

all: test

venv: $(VENV)/.ddg-stamp
$(VENV)/.ddg-stamp: requirements/dev-py311.txt tools/bootstrap_venv.sh
	tools/bootstrap_venv.sh "$(PYTHON311)" $(VENV) requirements/dev-py311.txt

venv313: $(VENV313)/.ddg-stamp
$(VENV313)/.ddg-stamp: requirements/dev-py313.txt tools/bootstrap_venv.sh
	@if [ -z "$(PYTHON313)" ]; then echo "make: Python 3.13 not found (pyenv install 3.13, or PYTHON313=...)"; exit 1; fi
	tools/bootstrap_venv.sh "$(PYTHON313)" $(VENV313) requirements/dev-py313.txt

# Blender 5.0.1 as a module, for benchmarks only (.venv50/bin/python benchmarks/NAME.py)
venv50: $(VENV50)/.ddg-stamp
$(VENV50)/.ddg-stamp: requirements/bench-py311-bpy50.txt tools/bootstrap_venv.sh
	tools/bootstrap_venv.sh "$(PYTHON311)" $(VENV50) requirements/bench-py311-bpy50.txt

wheels: venv
	$(PY) tools/fetch_wheels.py

build: venv wheels
	$(PY) tools/build_extension.py

test-solvers: venv
	$(PY) -m pytest tests/solvers -q

test-blender-5: build venv313
	$(PY313) -m pytest tests/blender -q

test: build venv313
	$(PY) -m pytest -q
	$(PY313) -m pytest tests/blender -q

demo: build
	$(PY) tools/run_demo.py

clean:
	rm -rf dist build out wheels
