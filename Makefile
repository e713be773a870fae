# Two entry points: `make demo` runs the city demo, `make test` the whole test suite.
# Each creates or refreshes the local virtual environment .venv from pyproject.toml first.
# The tests run in one worker process per core (pytest-xdist), the slow ones stolen by idle workers.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
ARGS ?=

.PHONY: demo test bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/python game/city_demo.py $(ARGS)

test: $(STAMP)
	$(BIN)/python -m pytest -q -n auto --dist worksteal

bench: $(STAMP)
	$(BIN)/python -m benchmarks.engine_overhead

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis
