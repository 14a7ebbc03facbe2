# rigtwin: the two quick-start commands are `make demo` and `make test`.
PYTHON ?= python3.11
VENV   ?= .venv
BIN    := $(VENV)/bin
OUT    ?= out/demo

.PHONY: setup browser demo test test-fast lint linktree docs bench data clean

$(BIN)/rigtwin: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,docs]'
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

# mypy, import-linter and pdoc read the package as it is installed (rigtwin/, rigtwin/twin/,
# rigtwin/pipeline/); build/lint/rigtwin links the repository's folders into that shape.
linktree:
	@mkdir -p build/lint/rigtwin
	@ln -sfn ../../../src/rigtwin/__init__.py build/lint/rigtwin/__init__.py
	@ln -sfn ../../../src/rigtwin/py.typed build/lint/rigtwin/py.typed
	@ln -sfn ../../../twin build/lint/rigtwin/twin
	@ln -sfn ../../../pipeline build/lint/rigtwin/pipeline

lint: setup linktree
	$(BIN)/ruff check twin pipeline src tests benchmarks data docs
	$(BIN)/mypy
	cd build/lint && PYTHONPATH=. ../../$(BIN)/lint-imports ../../pyproject.toml

# The API reference, from the docstrings: build/docs/api/index.html
docs: setup linktree
	cd build/lint && PYTHONPATH=. ../../$(BIN)/python ../../docs/build_api.py ../docs/api

bench: setup
	$(BIN)/python benchmarks/run.py --quick

data: setup
	$(BIN)/python data/make_campaign.py --out data/campaign
	$(BIN)/python data/make_ros2_control_campaign.py --out data/ros2_control_campaign

clean:
	rm -rf $(VENV) out build .pytest_cache .mypy_cache .ruff_cache
