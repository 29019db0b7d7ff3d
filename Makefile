# Developer entry points. `make demo` and `make test` work on a fresh machine:
# they create .venv, build the Rust extension into it (maturin) and install
# the test dependencies, re-installing only when sources change.

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
SOURCES := pyproject.toml Cargo.toml $(wildcard Cargo.lock) $(shell find crates python models -type f \( -name '*.rs' -o -name '*.py' -o -name '*.toml' -o -name '*.urdf' \) 2>/dev/null)
# The console's browser bundles (three.js, uPlot, urdf-loader; esbuild), built from npm packages.
FRONTEND := python/exorehab/console/frontend
FRONTEND_STAMP := python/exorehab/console/static/dist/.built
FRONTEND_SOURCES := $(FRONTEND)/package.json $(FRONTEND)/package-lock.json $(FRONTEND)/build.mjs $(wildcard $(FRONTEND)/src/*.ts)

.PHONY: demo test test-rust test-python lint perf bench install clean lock wheel wheel-smoke docs

demo: $(STAMP) $(FRONTEND_STAMP)
	$(BIN)/exorehab demo

test: test-rust test-python

test-rust:
	cargo test --workspace --exclude exorehab-py --release

test-python: $(STAMP) $(FRONTEND_STAMP)
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	cargo fmt --all -- --check
	cargo clippy --workspace --all-targets --release -- -D warnings
	RUSTDOCFLAGS="-D warnings" cargo doc -p exorehab-core --no-deps --release
	$(BIN)/ruff check python tests tools
	$(BIN)/ruff format --check python tests tools
	$(BIN)/mypy

# Speed figures (docs/performance.md): printed, never asserted.
perf: $(STAMP)
	$(BIN)/exorehab perf calls
	$(BIN)/exorehab perf ik
	$(BIN)/exorehab perf trial
	$(BIN)/exorehab perf suite
	$(BIN)/exorehab perf rt
	$(BIN)/exorehab perf gym
	$(BIN)/exorehab perf data
	cargo bench -p exorehab-core --bench dynamics

# The quick leaderboard (docs/bench.md); the full one: exorehab bench suites/default.toml --out out/bench
bench: $(STAMP)
	rm -rf out/bench_quick  # this build's results, as exorehab demo shows them
	$(BIN)/exorehab bench suites/default.toml --quick --out out/bench_quick

install: $(STAMP) $(FRONTEND_STAMP)

# The dependencies at the lock's exact versions, then the package itself (its
# ranges in pyproject.toml must admit them: pip check).
$(STAMP): $(SOURCES) requirements.lock
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade "pip>=24"
	$(BIN)/python -m pip install --quiet -r requirements.lock
	$(BIN)/python -m pip install --quiet --no-deps -e .
	$(BIN)/python -m pip check
	touch $(STAMP)

# The documentation site (MkDocs + mkdocstrings) into out/site, warnings as errors.
docs: $(STAMP)
	$(BIN)/mkdocs build --strict --quiet
	@echo "the documentation site: out/site/index.html"

# requirements.lock: what pyproject's ranges (with the test extra) resolve to today.
lock:
	tools/make_lock.sh

# An abi3 manylinux wheel in dist/, with the data folders and the console's bundles inside.
wheel: $(STAMP) $(FRONTEND_STAMP)
	$(BIN)/python tools/stage_package_data.py stage
	$(BIN)/maturin build --release --out dist || { $(BIN)/python tools/stage_package_data.py clean; exit 1; }
	$(BIN)/python tools/stage_package_data.py clean

# The wheel installed in a new virtualenv without Rust, used from outside the tree.
wheel-smoke: wheel
	tools/wheel_smoke.sh

$(FRONTEND_STAMP): $(FRONTEND_SOURCES)
	cd $(FRONTEND) && npm ci --no-audit --no-fund && node build.mjs
	touch $(FRONTEND_STAMP)

clean:
	rm -rf $(VENV) target dist
