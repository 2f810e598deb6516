# The README's two commands: `make demo` and `make test`.
# Each creates .venv on first use and installs erti into it.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test test-tal lint format clean clean-cache browser llvm

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,render]'
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/erti demo

# Headless Chromium for the report's browser test (Debian's package).
browser:
	@command -v chromium >/dev/null 2>&1 || { \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
	  || echo "warning: could not install chromium"; }

# libLLVM >= 19 for Mitsuba's CPU variant (erti[render]; Debian's package).
llvm:
	@ls /usr/lib/*/libLLVM.so.19* >/dev/null 2>&1 || { \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libllvm19 >/dev/null) \
	  || echo "warning: could not install libllvm19"; }

test: $(STAMP) browser llvm
	$(BIN)/ruff check src tests benchmarks studies
	$(BIN)/ruff format --check src tests benchmarks studies
	$(BIN)/python -m pytest

# The round trip through tal itself (erti[tal]). y-tal pins numpy < 2 (through nptyping),
# so it gets its own environment, with erti installed as a wheel (its own numba cache).
TALVENV := .venv-tal
test-tal:
	@test -x $(TALVENV)/bin/python || $(PYTHON) -m venv $(TALVENV)
	$(TALVENV)/bin/python -m pip install --quiet --upgrade pip
	$(TALVENV)/bin/python -m pip install --quiet '.[test,tal]'
	ERTI_REQUIRE_TAL=1 $(TALVENV)/bin/python -m pytest -p no:cacheprovider tests/io/test_tal.py

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks studies
	$(BIN)/ruff format --check src tests benchmarks studies

format: $(STAMP)
	$(BIN)/ruff format src tests benchmarks studies
	$(BIN)/ruff check --fix src tests benchmarks studies

clean: clean-cache
	rm -rf $(VENV) $(TALVENV) build dist src/*.egg-info .pytest_cache .ruff_cache

# numba's on-disk cache is keyed by the caller's source file only; `import erti` drops it
# when any of erti's sources changed (src/erti/_numba_cache.py). This clears it by hand.
clean-cache:
	find src -name '*.nbi' -delete -o -name '*.nbc' -delete
