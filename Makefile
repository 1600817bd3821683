# Dolly Studio. `make run` and `make test` work on a fresh machine: they create (or
# reuse) .venv, install the frontend's packages and build it, then start. Stamp files
# make a second run start in seconds: pip and npm only run again when their manifests
# change, the UI is rebuilt only when its sources do.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
NODE_STAMP := frontend/node_modules/.installed
UI := frontend/dist/index.html
UI_SOURCES := $(shell find frontend/src -type f 2>/dev/null) frontend/index.html frontend/vite.config.ts \
	frontend/tsconfig.json frontend/package.json

.PHONY: run test test-python test-frontend test-stress lint format bench bench-databases openapi chromium postgres clean-venv

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	@touch $(STAMP)

$(NODE_STAMP): frontend/package-lock.json
	cd frontend && npm ci --no-audit --no-fund --loglevel=error
	@touch $(NODE_STAMP)

# The API client is generated from the server's OpenAPI spec, so the spec is
# refreshed before every UI build (a test checks the committed copy is current).
frontend/openapi.json: $(STAMP) $(shell find app -name '*.py')
	@$(BIN)/dolly openapi --out frontend/openapi.json 2>/dev/null

$(UI): $(NODE_STAMP) frontend/openapi.json $(UI_SOURCES)
	cd frontend && npm run build --silent
	@touch $(UI)

openapi: frontend/openapi.json

# The studio: API and UI on http://127.0.0.1:8000, 3D viewer on :8080, sample demos
# on first start. Ctrl-C stops it.
run: $(STAMP) $(UI)
	$(BIN)/dolly up

# The whole suite: the frontend's unit tests, then Python's (browser tests included).
test: test-frontend test-python

test-frontend: $(UI)
	cd frontend && npm test --silent

# pytest runs one worker per core (pytest-xdist), each taking whole test files, so that a
# file's module-scoped fixtures (a running studio, a browser) are built once.
# PYTEST_WORKERS=0 runs everything in one process.
PYTEST_WORKERS ?= auto
test-python: $(STAMP) $(UI) chromium postgres
	$(BIN)/python -m pytest -n $(PYTEST_WORKERS) --dist loadfile $(PYTEST_ARGS)

# The suite on a busy machine: `make test` three times in a row while two CPU-bound
# processes run beside it (STRESS_RUNS, STRESS_BURNERS); prints each run's time.
test-stress: $(STAMP) $(UI) chromium postgres
	scripts/test-under-load

# The browser tests drive Debian's Chromium (Playwright's own download fails here).
chromium:
	@test -x /usr/bin/chromium || scripts/install-chromium

# The data-layer, job-queue and API tests also run on a real PostgreSQL server, which
# the tests start themselves from Debian's binaries (tests/postgres.py).
postgres:
	@scripts/install-postgres

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/python -m pytest -q -p no:cacheprovider tests/test_architecture.py

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

bench: $(STAMP) $(UI)
	$(BIN)/dolly bench env --table
	$(BIN)/dolly bench library --table
	$(BIN)/dolly bench teleop --table
	$(BIN)/dolly bench train --table
	$(BIN)/dolly bench agent --table

# The library on SQLite and on a throwaway PostgreSQL server, in one run.
bench-databases: $(STAMP) postgres
	$(BIN)/python scripts/bench_databases.py

clean-venv:
	rm -rf $(VENV) frontend/node_modules
