# make install: .venv with the project (idempotent; only re-runs when pyproject.toml changes)
# make run:     the dashboard at http://127.0.0.1:8080 (three-ball cascade)
# make test:    the whole test suite
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install run test lint bench clean

install: $(STAMP)

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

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
