# Dolly Studio. `make run` and `make test` work on a fresh machine: they create (or
# reuse) .venv and install what is missing. The stamp file makes a second run start
# in seconds: pip only runs again when pyproject.toml changes.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
VIDEO := data/dolly_in_expert.gif

.PHONY: run test lint format bench clean-venv

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	@touch $(STAMP)

# Until the studio exists: the scripted expert films one dolly-in and writes the
# camera view with its framing overlay.
run: $(STAMP)
	@mkdir -p data
	$(BIN)/dolly sim --task full --start P3 --episodes 1 --video $(VIDEO)
	@echo ""
	@echo "The camera view of the expert's dolly-in is in $(VIDEO)"

test: $(STAMP)
	$(BIN)/python -m pytest $(PYTEST_ARGS)

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

bench: $(STAMP)
	$(BIN)/dolly bench env --table
	$(BIN)/dolly bench library --table

clean-venv:
	rm -rf $(VENV)
