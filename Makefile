# Two commands for a fresh machine (README): `make demo` and `make test`.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

$(BIN)/volcano-sph: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e ".[dev]"
	touch $@

setup: $(BIN)/volcano-sph

demo: setup
	$(BIN)/volcano-sph run cases/dam_break.toml --out runs/dam_break --overwrite

test: setup
	$(BIN)/python -m pytest -q -m "not slow"

bench: setup
	$(BIN)/python -m benchmarks.bench_step --counts 10000 30000

.PHONY: setup demo test bench
