# flexcosim: every target creates what it needs on a fresh machine.
#   make demo   environment + FMUs + .ssp archives, then the paper's examples (plots, CSV)
#   make test   environment + FMUs, then the whole test suite
#   make bench  benchmarks (see benchmarks/README.md)
#   make lint   ruff

PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.flexcosim-installed
BUILD ?= build
OUT ?= results
SOURCES := $(shell find fmus orchestrator ssp -name '*.py' -o -name '*.ssd' -o -name '*.ssv' 2>/dev/null)

.PHONY: all env build demo test bench lint clean

all: build

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test,tools,dask]"
	touch $(STAMP)

env: $(STAMP)

$(BUILD)/.built: $(STAMP) $(SOURCES)
	$(VENV)/bin/flexcosim build --out $(BUILD)
	touch $@

build: $(BUILD)/.built

demo: build
	$(PY) -m orchestrator.demo --build $(BUILD) --out $(OUT)

test: build
	FLEXCOSIM_BUILD_DIR= $(PY) -m pytest -q -ra

bench: build
	$(PY) benchmarks/run_benchmarks.py --build $(BUILD)

lint: $(STAMP)
	$(VENV)/bin/ruff check .

clean:
	rm -rf $(BUILD) $(OUT) .pytest_cache
