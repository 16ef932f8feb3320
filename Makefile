# flexcosim: every target creates what it needs on a fresh machine.
#   make demo   environment + FMUs + .ssp archives, then the paper's examples (plots, CSV)
#   make test   environment + FMUs, then the whole test suite
#   make test-properties  the property-based tests, long profile
#   make bench  benchmarks (see benchmarks/README.md)
#   make lint   ruff

PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.flexcosim-installed
BUILD ?= build
OUT ?= results
SOURCES := $(shell find fmus orchestrator ssp -name '*.py' -o -name '*.ssd' -o -name '*.ssv' -o -name '*.c' -o -name '*.h' 2>/dev/null)

.PHONY: all env build demo test test-properties bench lint clean

all: build

# ecospy (an SSP tool the tests cross-check against) needs Debian's libtbb12; installed
# when missing and apt-get is usable (root), skipped otherwise (those tests then skip).
SYSTEM_DEPS := libtbb12

$(STAMP): pyproject.toml
	@if command -v dpkg >/dev/null 2>&1 && ! dpkg -s $(SYSTEM_DEPS) >/dev/null 2>&1; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    (apt-get install -y -q $(SYSTEM_DEPS) >/dev/null 2>&1 || \
	     (apt-get update -q >/dev/null && apt-get install -y -q $(SYSTEM_DEPS) >/dev/null)) \
	    || echo "warning: could not install $(SYSTEM_DEPS); the ecospy checks will be skipped"; \
	  else echo "note: $(SYSTEM_DEPS) missing and not root; the ecospy checks will be skipped"; fi; \
	fi
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test,tools,dask]"
	@# ecospy installs its ecos program without the execute bit
	-chmod +x $(VENV)/Scripts/ecos $(VENV)/Scripts/proxyfmu 2>/dev/null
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

# The property-based tests with many more examples than the suite's bounded profile.
test-properties: build
	FLEXCOSIM_BUILD_DIR= FLEXCOSIM_PROPERTY_EXAMPLES=200 $(PY) -m pytest -q tests/test_properties.py

bench: build
	$(PY) benchmarks/run_benchmarks.py --build $(BUILD)

lint: $(STAMP)
	$(VENV)/bin/ruff check .

clean:
	rm -rf $(BUILD) $(OUT) .pytest_cache
