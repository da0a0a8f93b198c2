# The README's two commands: `make demo` and `make test`. Each sets itself up first.
VENV := .venv
BIN := $(VENV)/bin
OUT ?= runs/demo

.PHONY: setup demo test bench lint

setup:
	@bash scripts/bootstrap.sh

demo: setup
	$(BIN)/roverslam demo --out $(OUT)

test: setup
	$(BIN)/python -m pytest -q

bench: setup
	OPENBLAS_NUM_THREADS=1 $(BIN)/python benchmarks/run.py

lint: setup
	$(BIN)/ruff check . && $(BIN)/ruff format --check .
