# Two commands do all the set-up on a fresh machine (only Python >= 3.11 and make needed):
#   make design   -> builds .venv, runs the full UUV design with its report (results/uuv/)
#   make test     -> builds .venv, runs the whole test suite
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: design test doctest lint bench clean

# uv resolves and installs the same packages as pip in 16 s instead of 30 s (bytecode compiled
# at install, as pip does, so that the first imports of every test process stay fast); where it
# cannot (no uv wheel, an index only pip is configured for), pip does the install as before
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	( $(BIN)/pip install --quiet uv && \
	  $(BIN)/uv pip install --quiet --compile-bytecode --python $(BIN)/python -e ".[test]" ) || \
	( $(BIN)/pip install --quiet --upgrade pip && $(BIN)/pip install --quiet -e ".[test]" )
	touch $(STAMP)

design: $(STAMP)
	$(BIN)/jaxmode design

test: $(STAMP)
	$(BIN)/python -m pytest -n 2 --dist loadgroup --no-loadscope-reorder

# the docstrings' examples (about 2 minutes on 2 cores; not part of `make test`, which has
# a 10-minute budget): six had drifted from what the code prints until 2026-12-24
doctest: $(STAMP)
	$(BIN)/python -m pytest -n 2 -p no:cacheprovider --doctest-modules jaxmode

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

bench: $(STAMP)
	$(BIN)/python -m benchmarks.run_all

clean:
	rm -rf $(VENV) results .pytest_cache .jax_cache
