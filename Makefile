# One command each (see README):
#   make demo   -- set up .venv and run the main job (FORTE on ForteCorridor-v0, writes a GIF)
#   make test   -- set up .venv and run the default (CI) test suite
#   make test-all -- the same with the slow tests (training, full evaluations; docs/developer.md)
#   make bench  -- env steps/s of every registered id (forte-gym bench env)
# setup installs the test and ray extras (ray: ~81 MB download, ~260 MB installed, ~11 s on
# this project's 2-core machine) so CI runs the local-vs-Ray eval-nav test.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
# torch==2.13.0 is a CPU build on this project's machines (installs from local disk in
# seconds); elsewhere pip takes it from PyPI. Override with `make TORCH_SPEC=torch setup`.
TORCH_SPEC ?= torch==2.13.0

.PHONY: setup demo test test-all lint bench clean

$(VENV)/.installed: setup.py
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q "$(TORCH_SPEC)" || $(PY) -m pip install -q "torch>=2.1"
	$(PY) -m pip install -q -e ".[test,ray]"
	touch $@

setup: $(VENV)/.installed

demo: setup
	$(VENV)/bin/forte-gym demo

test: setup
	$(PY) -m pytest -m "not slow" -q

test-all: setup
	$(PY) -m pytest -q

lint: setup
	$(VENV)/bin/ruff check .

bench: setup
	$(VENV)/bin/forte-gym bench env

clean:
	rm -rf $(VENV) build *.egg-info
