# Two commands: `make demo` runs the main job, `make test` runs the whole suite.
# Each creates .venv/ if missing, installs the project into it and builds the FMU.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test fmu bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e .
	touch $(STAMP)

fmu: $(STAMP)
	$(BIN)/v15 fmu build

demo: fmu
	$(BIN)/v15 demo

test: fmu
	$(BIN)/python -m pytest -q

bench: fmu
	$(BIN)/python benchmarks/run_all.py

clean:
	rm -rf build
