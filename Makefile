# rigtwin: the two quick-start commands are `make demo` and `make test`.
PYTHON ?= python3.11
VENV   ?= .venv
BIN    := $(VENV)/bin
OUT    ?= out/demo

.PHONY: setup lock browser demo test test-simd test-fast lint linktree docs bench readme-numbers data clean

# The environment is installed from requirements.lock: exact versions with their hashes, the
# ones every published number comes from. pyproject.toml keeps the ranges a user's own
# environment may hold; `make lock` re-resolves those ranges into the lock (CONTRIBUTING.md).
LOCK := requirements.lock
UV_VERSION := 0.13.15

$(BIN)/rigtwin: pyproject.toml $(LOCK)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --require-hashes --no-deps -r $(LOCK)
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e .
	@touch $@

setup: $(BIN)/rigtwin

# Re-resolve pyproject.toml's ranges (with the test and docs extras, and the build backend
# that installs the checkout) into requirements.lock, with every file's hash, for CPython 3.11
# on Linux x86-64. Run it on purpose, then `make setup` and the tests, and commit both files.
lock:
	$(PYTHON) -m venv build/lock-tool
	build/lock-tool/bin/python -m pip install --quiet uv==$(UV_VERSION)
	printf 'setuptools>=77\nwheel\n' > build/lock-tool/build.in
	build/lock-tool/bin/uv pip compile pyproject.toml build/lock-tool/build.in \
	    --extra test --extra docs --generate-hashes --python-version 3.11 \
	    --python-platform x86_64-unknown-linux-gnu --no-header --quiet -o build/lock-tool/lock.txt
	{ echo '# Exact versions and hashes for make setup, made by make lock from pyproject.toml (do not edit).'; \
	  cat build/lock-tool/lock.txt; } > $(LOCK)

demo: setup
	$(BIN)/rigtwin demo --out $(OUT)

# Headless Chromium for the report's browser test (Debian's package; the test says why it
# skips where none can be installed).
browser:
	-bash tests/setup_browser.sh

# --dist loadgroup: the tests of one xdist_group (those sharing an expensive module fixture, such
# as the demo's one run) go to one worker, which runs the fixture once; the rest are balanced.
test: setup browser
	$(BIN)/python -m pytest -n 2 --dist loadgroup tests

# The golden and determinism tests (marker `determinism`) once more with numpy's highest SIMD
# dispatch level on this machine switched off (NPY_DISABLE_CPU_FEATURES): numpy's kernels then
# take other code paths, whose last bits differ, as they do on a machine with other SIMD features.
test-simd: setup
	@level=$$($(BIN)/python tests/simd_level.py); \
	if [ -z "$$level" ]; then \
	  echo "test-simd: numpy dispatches no level above its baseline here; nothing to lower"; \
	else \
	  echo "test-simd: NPY_DISABLE_CPU_FEATURES=$$level"; \
	  NPY_DISABLE_CPU_FEATURES=$$level $(BIN)/python -m pytest -n 2 --dist loadgroup -m determinism tests; \
	fi

test-fast: setup
	$(BIN)/python -m pytest -n 2 --dist loadgroup -m "not slow" tests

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

# Every number the README quotes, from the commands it names (docs/readme_numbers.py; about
# 30 min on 2 cores, most of it the full-size benchmarks). GROUPS=demo,paper for some of them.
readme-numbers: setup
	$(BIN)/python docs/readme_numbers.py $(if $(GROUPS),--only $(GROUPS))

data: setup
	$(BIN)/python data/make_campaign.py --out data/campaign
	$(BIN)/python data/make_ros2_control_campaign.py --out data/ros2_control_campaign

clean:
	rm -rf $(VENV) out build .pytest_cache .mypy_cache .ruff_cache
