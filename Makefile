# vamos-sim developer entry points. `make demo` and `make test` are the two commands a new user runs.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: install demo test test-fast lint format bench clean

# Idempotent: reinstalls only when pyproject.toml changes (the stamp is older than it). pip is not
# quiet: the first install brings torch, JAX, MuJoCo, Ray (~3 GB; minutes), and says so.
install: $(STAMP)
$(STAMP): pyproject.toml
	@test -x $(PY) || { echo "make install: creating $(VENV) with $(PYTHON)"; $(PYTHON) -m venv $(VENV); }
	@echo "make install: installing vamos-sim and its extras (test, mjx, vlm, ray) into $(VENV):"
	@echo "  the first time pip installs about 3 GB (torch, JAX, MuJoCo, Ray): several minutes"
	$(PY) -m pip install --progress-bar on "torch==2.13.0" -e ".[test,mjx,vlm,ray]"
	@touch $(STAMP)
	@echo "make install: done ($(VENV); run again only when pyproject.toml changes)"

demo: install
	$(VENV)/bin/vamos-sim demo --out demo_out

test: install
	$(PY) -m pytest -q

# For development: the suite without the tests marked slow (over ~20 s each here).
test-fast: install
	$(PY) -m pytest -q -m "not slow"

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
