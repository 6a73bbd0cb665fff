# thermid: two-command set-up.  `make demo` then `make test`.
PY ?= python3.11
VENV ?= .venv
BIN := $(VENV)/bin
export DVC_NO_ANALYTICS := 1
export PYTHONHASHSEED := 0

.PHONY: demo test test-controls bench lint install clean-data

$(BIN)/thermid: pyproject.toml
	@command -v $(PY) >/dev/null 2>&1 || { echo "python3.11 not found; set PY=/path/to/python3.11"; exit 1; }
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e ".[dev,dask]"
	@touch $(BIN)/thermid

install: $(BIN)/thermid

## demo: create .venv, install, write the sample fleet, run the pipeline (dvc repro), print the report path
demo: install
	$(BIN)/python -m thermid.demo

## test: the whole test suite on both cores; testbench fleets are cached in $(THERMID_TEST_CACHE)
## (built on the first run, reused while the code that makes them is unchanged)
THERMID_TEST_CACHE ?= $(CURDIR)/.test-cache
export THERMID_TEST_CACHE
test: install
	$(BIN)/python -m pytest -n 2 --dist loadgroup --no-loadscope-reorder -p no:cacheprovider

## test-controls: the long statistical controls too (the 20-set rich-truth control of the
## out-of-library diagnosis, ~7 CPU min), -m stats
test-controls: install
	THERMID_LONG_CONTROLS=1 $(BIN)/python -m pytest -n 2 --dist loadgroup --no-loadscope-reorder -p no:cacheprovider -m stats

## bench: benchmark scripts (ratios against peers measured in the same run)
bench: install
	$(BIN)/python bench/sim.py
	$(BIN)/python bench/ingest.py
	$(BIN)/python bench/fit.py

## lint: ruff
lint: install
	$(BIN)/ruff check thermid tests bench

clean-data:
	rm -rf data lake results reports_out runs
