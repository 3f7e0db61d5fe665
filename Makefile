# vamos-sim developer entry points. `make demo` and `make test` are the two commands a new user runs.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: install demo test lint format bench clean

# Idempotent: reinstalls only when pyproject.toml changes (the stamp is older than it).
install: $(STAMP)
$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet "torch==2.13.0" -e ".[test,mjx,vlm,ray]"
	@touch $(STAMP)

demo: install
	$(VENV)/bin/vamos-sim demo --out demo_out

test: install
	$(PY) -m pytest -q

lint: install
	$(VENV)/bin/ruff check vamos_sim tests scripts examples
	$(VENV)/bin/ruff format --check vamos_sim tests scripts examples
	$(VENV)/bin/mypy

format: install
	$(VENV)/bin/ruff check --fix vamos_sim tests scripts examples
	$(VENV)/bin/ruff format vamos_sim tests scripts examples

bench: install
	$(PY) scripts/bench_terrain.py
	$(PY) scripts/bench_engine.py

clean:
	rm -rf demo_out .pytest_cache .mypy_cache .ruff_cache
