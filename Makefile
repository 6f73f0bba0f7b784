# Two entry points: `make demo` (the main job) and `make test`. Each sets itself up.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test docs docs-check lint bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/mpmkit reproduce

test: $(STAMP)
	tools/ensure-browser
	tools/ensure-postgres
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks
	$(MAKE) docs-check
	# one BLAS thread, as the mpmkit command runs (the suite: 410 s against 576 s on two
	# threads on 2 cores); a caller's OPENBLAS_NUM_THREADS wins (tools/vary-machine)
	OPENBLAS_NUM_THREADS=$${OPENBLAS_NUM_THREADS:-1} $(BIN)/python -m pytest

# The documentation builds without a warning (a fresh environment: docstrings are re-read).
docs-check: $(STAMP)
	$(BIN)/python -m sphinx -W --keep-going -E -q -b dummy -d docs/_build/doctrees docs docs/_build/dummy

docs: $(STAMP)
	$(BIN)/python -m sphinx -W --keep-going -q -b html -d docs/_build/doctrees docs docs/_build/html

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_closed_loop.py

clean:
	rm -rf $(VENV) build src/*.egg-info .pytest_cache .ruff_cache docs/_build
