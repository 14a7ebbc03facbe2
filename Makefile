# rigtwin: the two quick-start commands are `make demo` and `make test`.
PYTHON ?= python3.11
VENV   ?= .venv
BIN    := $(VENV)/bin
OUT    ?= out/demo

.PHONY: setup browser demo test test-fast lint bench data clean

$(BIN)/rigtwin: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	@touch $@

setup: $(BIN)/rigtwin

demo: setup
	$(BIN)/rigtwin demo --out $(OUT)

# Headless Chromium for the report's browser test (Debian's package; the test says why it
# skips where none can be installed).
browser:
	-bash tests/setup_browser.sh

test: setup browser
	$(BIN)/python -m pytest -n 2 tests

test-fast: setup
	$(BIN)/python -m pytest -n 2 -m "not slow" tests

lint: setup
	$(BIN)/ruff check twin pipeline tests benchmarks
	$(BIN)/mypy

bench: setup
	$(BIN)/python benchmarks/run.py --quick

data: setup
	$(BIN)/python data/make_campaign.py --out data/campaign

clean:
	rm -rf $(VENV) out .pytest_cache .mypy_cache .ruff_cache
