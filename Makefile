# canwatch: one command to run the demo dashboard, one to run every check.
#   make run    set up, then serve the dashboard on the built-in demo robot
#   make test   set up, then run every check (ruff, mypy, pytest, svelte-check, vitest, Playwright)
#   make dist   the Python package: dist/canwatch-<version>-py3-none-any.whl and the sdist
#   make ipk    the SystemCore package: dist/canwatch_<version>_<arch>.ipk (ARCH=, PYTHON=)
SHELL := /bin/bash
# the interpreter that creates .venv (PYTHON is the SystemCore package's target Python)
VENV_PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.canwatch-setup
HOST ?= 127.0.0.1
PORT ?= 8080
# `make ipk`: the controller's CPU architecture, Python (major.minor) and newest glibc;
# SystemCore's are aarch64, 3.13 and 2.38 (sources in docs/deploy.md)
ARCH ?= aarch64
PYTHON ?= 3.13
GLIBC ?= 2.38

.PHONY: setup backend-setup frontend-setup run test lint typecheck pytest frontend-test e2e bench dist ipk clean

setup: backend-setup frontend-setup

backend-setup: $(STAMP)

$(STAMP): backend/requirements.lock backend/pyproject.toml
	test -x $(BIN)/python || $(VENV_PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check -r backend/requirements.lock
	$(BIN)/python -m pip install -q --disable-pip-version-check --no-deps -e backend
	touch $@

# npm packages, Debian's chromium (for the browser tests) and frontend/dist
frontend-setup:
	bash scripts/setup-frontend.sh

run: setup
	$(BIN)/canwatch serve --demo --host $(HOST) --port $(PORT)

lint: backend-setup
	$(BIN)/ruff check backend tests bench scripts
	$(BIN)/ruff format --check backend tests bench scripts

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

# A pure-Python wheel and sdist carrying the spec data and the built dashboard
# (backend/setup.py); `pipx install dist/canwatch-*.whl` needs nothing else.
dist: backend-setup
	bash scripts/setup-frontend.sh --no-browser
	rm -f dist/canwatch-*.whl dist/canwatch-*.tar.gz
	$(BIN)/python -m build --outdir dist backend

# The SystemCore package: the wheel, every dependency as a wheel for ARCH/PYTHON, a
# hardened systemd unit, an icon and the install scripts (scripts/build_ipk.py).
ipk: dist
	$(BIN)/python scripts/build_ipk.py --dist-dir dist --arch $(ARCH) --python $(PYTHON) \
	  --glibc $(GLIBC) --port $(PORT) --constraints backend/requirements.lock --out dist

clean:
	rm -rf $(VENV) frontend/node_modules frontend/dist test-artifacts dist
