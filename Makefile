# The two commands of the quick start, `make reproduce` and `make test`, each set up the virtual
# environment in .venv by themselves, with what that command needs: the package (editable) and
# the experiments and plot extras for the reproduction, the dev extra for the tests and the
# tools. Each set is installed once, and again when pyproject.toml changes.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
REPRODUCE_EXTRAS := experiments,plot
DEV_EXTRAS := dev
DEV := $(VENV)/.installed-dev
REPRODUCE := $(VENV)/.installed-reproduce
DOCS := $(VENV)/.installed-docs

.PHONY: venv test reproduce bench docs lint format typecheck check clean

venv: $(DEV)

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(DEV): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e ".[$(DEV_EXTRAS)]"
	touch $@

$(REPRODUCE): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e ".[$(REPRODUCE_EXTRAS)]"
	touch $@

# The docs extra (Sphinx, MyST, numpydoc), installed beside the dev extra by `make docs`.
$(DOCS): $(DEV)
	$(BIN)/python -m pip install --quiet -e ".[$(DEV_EXTRAS),docs]"
	touch $@

# Two worker processes (pytest-xdist), each test file kept in one of them, and one BLAS thread
# per worker, so that two workers on two cores do not fight over four threads.
TEST_WORKERS ?= 2

test: $(DEV)
	OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 \
		$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile

reproduce: $(REPRODUCE)
	$(BIN)/choicelfd reproduce

bench: $(DEV)
	$(BIN)/python benchmarks/run.py

# The documentation site, into docs/_build/html; any warning fails the build.
docs: $(DOCS)
	$(BIN)/sphinx-build -W --keep-going -q -b html docs docs/_build/html

lint: $(DEV)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks

format: $(DEV)
	$(BIN)/ruff format src tests benchmarks
	$(BIN)/ruff check --fix src tests benchmarks

typecheck: $(DEV)
	$(BIN)/mypy

check: lint typecheck test

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache docs/_build docs/api/generated
