# Two entry points do all the set-up: `make repro` (the study) and `make test` (the fast tests;
# `make test-all` runs every test, end-to-end and browser included).
# Each creates the virtual environment in .venv first when it is missing or out of date.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# Stage commands in dvc.yaml call `python`: make it the environment's.
export PATH := $(CURDIR)/$(VENV)/bin:$(PATH)
export VIRTUAL_ENV := $(CURDIR)/$(VENV)

.PHONY: repro test test-all env bench clean-env

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	# CPU-only torch first, from its exact pin and with pip: a looser spec pulls a multi-GB CUDA build.
	$(BIN)/pip install --quiet torch==2.13.0
	# The rest, at the versions of constraints.txt, with uv's pip interface: the same packages pip installs,
	# bytecode compiled as pip does, in a third of the time (62 s against 180-225 s here with an empty uv
	# cache). torch is already there at its pin, so uv downloads no other build of it.
	$(BIN)/pip install --quiet uv==0.13.8
	$(BIN)/uv pip install --quiet --python $(BIN)/python --compile-bytecode -c constraints.txt -e '.[dev,bench]'
	touch $(STAMP)

env: $(STAMP)

repro: $(STAMP)
	dvc repro

# the benchmarks (timings, memory, throughput) -> reports/benchmarks.md; not part of `dvc repro`
bench: $(STAMP)
	dvc repro pipeline/bench/dvc.yaml

# the fast tier: unit and small integration tests (the end-to-end ones are marked slow)
test: $(STAMP)
	python -m pytest -m "not slow"

# every test, with the slowest listed
test-all: $(STAMP)
	python -m pytest --durations=30

clean-env:
	rm -rf $(VENV)
