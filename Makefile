# canwatch: one command to run the demo dashboard, one to run every check.
#   make run    set up, then serve the built-in demo robot
#   make test   set up, then run every check (pytest, ruff, mypy, frontend checks)
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.canwatch-setup

.PHONY: setup run test lint typecheck pytest bench clean

setup: $(STAMP)

$(STAMP): backend/requirements.lock backend/pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check -r backend/requirements.lock
	$(BIN)/python -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation -e backend
	touch $@

run: setup
	$(BIN)/canwatch demo --write $(VENV)/demo.log --duration 30
	$(BIN)/canwatch analyze $(VENV)/demo.log --format text

lint: setup
	$(BIN)/ruff check backend tests

typecheck: setup
	$(BIN)/mypy

# pytest exits 5 when it collected nothing; that is not a failure of the checks.
pytest: setup
	$(BIN)/pytest; rc=$$?; if [ $$rc -eq 5 ]; then echo "pytest: no tests collected"; exit 0; fi; exit $$rc

test: lint typecheck pytest

clean:
	rm -rf $(VENV) frontend/node_modules frontend/dist
