# flexcosim: every target creates what it needs on a fresh machine.
#   make demo   environment + FMUs + .ssp archives, then the paper's examples (plots, CSV)
#   make test   environment + FMUs, then the whole test suite, then test-interpreters
#   make test-fast  the suite without the tests marked slow
#   make test-interpreters  the golden, native-identity and FMU tests on every other Python
#               3.10-3.13 this machine has (a venv each, .venv-3.X)
#   make test-properties  the property-based tests, long profile
#   make bench  benchmarks (see benchmarks/README.md)
#   make lint   ruff

PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.flexcosim-installed
EXTRAS ?= test,tools,dask
BUILD ?= build
OUT ?= results
SOURCES := $(shell find fmus orchestrator ssp -name '*.py' -o -name '*.ssd' -o -name '*.ssv' -o -name '*.c' -o -name '*.h' 2>/dev/null)

.PHONY: all env build demo test test-fast test-interpreters test-properties bench lint clean

all: build

# ecospy (an SSP tool the tests cross-check against) needs Debian's libtbb12, and fmusim
# (FLEXCOSIM_FMUSIM, docs/hosting.md) Debian's libminizip1 and libxml2; installed when missing
# and apt-get is usable (root), skipped otherwise (those tests then skip).
SYSTEM_DEPS := libtbb12 libminizip1 libxml2

$(STAMP): pyproject.toml
	@if command -v dpkg >/dev/null 2>&1 && ! dpkg -s $(SYSTEM_DEPS) >/dev/null 2>&1; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    (apt-get install -y -q $(SYSTEM_DEPS) >/dev/null 2>&1 || \
	     (apt-get update -q >/dev/null && apt-get install -y -q $(SYSTEM_DEPS) >/dev/null)) \
	    || echo "warning: could not install $(SYSTEM_DEPS); the ecospy checks will be skipped, fmusim will not run"; \
	  else echo "note: $(SYSTEM_DEPS) missing and not root; the ecospy checks will be skipped, fmusim will not run"; fi; \
	fi
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[$(EXTRAS)]"
	@# ecospy installs its ecos program without the execute bit
	-chmod +x $(VENV)/Scripts/ecos $(VENV)/Scripts/proxyfmu 2>/dev/null
	touch $(STAMP)

env: $(STAMP)

$(BUILD)/.built: $(STAMP) $(SOURCES)
	$(VENV)/bin/flexcosim build --out $(BUILD)
	touch $@

build: $(BUILD)/.built

demo: build
	$(PY) -m flexcosim.cli.demo --build $(BUILD) --out $(OUT)

# The suite runs over the build this target just made (a test that changed it fails the
# session: tests/conftest.py); `make test-fast` leaves out the tests marked slow.
test: build
	FLEXCOSIM_BUILD_DIR=$(abspath $(BUILD)) $(PY) -m pytest -q -ra
	$(MAKE) --no-print-directory test-interpreters

# The tests whose results are promised bit for bit (goldens, native twins) and the FMUs' own,
# on each of INTERPRETERS other than $(PYTHON)'s: one venv per interpreter (.venv-3.X, the
# project with its fmu-tests extra) over the FMUs and archives of $(BUILD), which hold no
# compiled Python (the pythonfmu FMUs run in the host's interpreter). A missing interpreter is
# skipped in one line (docs/README.md, "Testing").
INTERPRETERS ?= 3.10 3.11 3.12 3.13
INTERPRETER_TESTS ?= tests/fmus/test_golden.py tests/fmus/test_native_fmus.py tests/fmus/test_plant_fmu.py \
	tests/fmus/test_controller_fmu.py tests/fmus/test_reference.py tests/fmus/test_fmu_conformance.py \
	tests/fmus/test_start_values.py tests/fmus/test_fmu_messages.py tests/fmus/test_order_of_operations.py

test-interpreters: build
	@default=$$($(PY) -c 'import sys; print("%d.%d" % sys.version_info[:2])'); \
	for version in $(INTERPRETERS); do \
	  [ "$$version" = "$$default" ] && continue; \
	  python=; \
	  for candidate in $$(command -v python$$version) \
	      $$(ls -d $${PYENV_ROOT:-$$HOME/.pyenv}/versions/$$version.*/bin/python$$version 2>/dev/null | sort -V -r); do \
	    if "$$candidate" -c 'import sys' >/dev/null 2>&1; then python=$$candidate; break; fi; \
	  done; \
	  if [ -z "$$python" ]; then echo "test-interpreters: no python$$version on this machine: skipped"; continue; fi; \
	  echo "test-interpreters: Python $$version ($$python), venv .venv-$$version"; \
	  start=$$(date +%s); \
	  $(MAKE) --no-print-directory env PYTHON=$$python VENV=.venv-$$version EXTRAS=fmu-tests >/dev/null || exit 1; \
	  FLEXCOSIM_BUILD_DIR=$(abspath $(BUILD)) .venv-$$version/bin/python -m pytest -q -p no:cacheprovider \
	    $(INTERPRETER_TESTS) || exit 1; \
	  echo "test-interpreters: Python $$version passed in $$(( $$(date +%s) - start )) s"; \
	done

test-fast: build
	FLEXCOSIM_BUILD_DIR=$(abspath $(BUILD)) $(PY) -m pytest -q -ra -m "not slow"

# The property-based tests with many more examples than the suite's bounded profile.
test-properties: build
	FLEXCOSIM_BUILD_DIR= FLEXCOSIM_PROPERTY_EXAMPLES=200 $(PY) -m pytest -q tests/fmus/test_properties.py

bench: build
	$(PY) benchmarks/run_benchmarks.py --build $(BUILD)

lint: $(STAMP)
	$(VENV)/bin/ruff check .

clean:
	rm -rf $(BUILD) $(OUT) .pytest_cache
