# make install: .venv with the project, and the engine's numba kernels compiled (idempotent)
# make run:     the dashboard at http://127.0.0.1:8080 (three-ball cascade)
# make test:    the whole test suite
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
KERNELS := $(VENV)/.kernels

.PHONY: install run test lint bench clean

install: $(STAMP) $(KERNELS)

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

# the engine's numba kernels compiled into their cache whenever the engine's code changed (a
# first run would otherwise stall for seconds at its first ticks while they compile)
$(KERNELS): $(STAMP) $(wildcard engine/*.py engine/*/*.py)
	$(BIN)/python -m engine.warmup
	@touch $(KERNELS)

run: install
	$(BIN)/juggle serve

test: install
	$(BIN)/python -m pytest

lint: install
	$(BIN)/ruff check engine webapp tests tools
	$(BIN)/ruff format --check engine webapp tests tools

bench: install
	$(BIN)/python tools/bench.py

clean:
	rm -rf $(VENV) build *.egg-info
