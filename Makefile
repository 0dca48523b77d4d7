# canwatch: one command to run the demo dashboard, one to run every check.
#   make run    set up, then serve the dashboard on the built-in demo robot
#   make test   set up, then run every check (ruff, mypy, pytest, svelte-check, vitest, Playwright)
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.canwatch-setup
HOST ?= 127.0.0.1
PORT ?= 8080

.PHONY: setup backend-setup frontend-setup run test lint typecheck pytest frontend-test e2e bench clean

setup: backend-setup frontend-setup

backend-setup: $(STAMP)

$(STAMP): backend/requirements.lock backend/pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check -r backend/requirements.lock
	$(BIN)/python -m pip install -q --disable-pip-version-check --no-deps -e backend
	touch $@

# npm packages, Debian's chromium (for the browser tests) and frontend/dist
frontend-setup:
	bash scripts/setup-frontend.sh

run: setup
	$(BIN)/canwatch serve --demo --host $(HOST) --port $(PORT)

lint: backend-setup
	$(BIN)/ruff check backend tests bench
	$(BIN)/ruff format --check backend tests bench

typecheck: backend-setup
	$(BIN)/mypy

# pytest exits 5 when it collected nothing; that is not a failure of the checks.
# after setup: the browser benchmark's quick test needs frontend/dist and chromium
pytest: setup
	$(BIN)/pytest; rc=$$?; if [ $$rc -eq 5 ]; then echo "pytest: no tests collected"; exit 0; fi; exit $$rc

frontend-test: frontend-setup
	cd frontend && npm run --silent check
	cd frontend && npx tsc -p bench
	cd frontend && npm run --silent test

# the dashboard in Debian's chromium against a real `canwatch serve --replay`
e2e: setup
	cd frontend && npm run --silent e2e

test: lint typecheck pytest frontend-test e2e

bench: setup
	$(BIN)/python bench/run_all.py

clean:
	rm -rf $(VENV) frontend/node_modules frontend/dist test-artifacts
