# pixelray entry points. `make help` lists them.
SHELL := /bin/bash
VENV  ?= .venv
PY    := $(VENV)/bin/python
PIP   := $(VENV)/bin/pip
STAMP := $(VENV)/.deps-stamp
BENCH_VENV ?= .venv-bench

.PHONY: help check-rust setup extension web wheel demo docs-screenshots test test-rust test-python test-web goldens goldens-check bench lint clean

help: ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | sed 's/:.*## /\t/' | column -t -s "$$(printf '\t')"

# The oldest Rust that builds the crates (Cargo.toml's rust-version).
RUST_MIN := $(shell sed -n 's/^rust-version *= *"\(.*\)"/\1/p' Cargo.toml)

check-rust: ## check that cargo and rustc are there and at least Cargo.toml's rust-version
	@v=$$(rustc --version 2>/dev/null | cut -d' ' -f2); command -v cargo >/dev/null && [ -n "$$v" ] && \
	  [ "$$(printf '%s\n%s\n' "$(RUST_MIN)" "$$v" | sort -V | head -n1)" = "$(RUST_MIN)" ] || \
	  { echo "pixelray needs Rust $(RUST_MIN) or newer (found: $${v:-none}); .ci/run installs Debian's rustc-web and cargo-web, or install a current toolchain"; exit 1; }

# The build tool (pyproject.toml's build-system); every other package comes from pyproject.toml.
$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q "maturin>=1.9,<2"
	touch $(STAMP)

setup: $(STAMP) ## create the virtual environment (the build tool; `extension` adds pyproject.toml's dependencies)

extension: check-rust setup ## build the Rust extension into the virtual environment, with pyproject.toml's dependencies and its test extra
	VIRTUAL_ENV=$(abspath $(VENV)) $(VENV)/bin/maturin develop --release -q -E test

WEB_STAMP := web/node_modules/.install-stamp
$(WEB_STAMP): web/package.json web/package-lock.json
	@command -v npm >/dev/null || { echo "npm is missing: run .ci/run or install Node.js"; exit 1; }
	cd web && npm ci --no-audit --no-fund --loglevel=error
	touch $(WEB_STAMP)

web: $(WEB_STAMP) ## build the web client into python/pixelray/web (the package carries it), and the notebook's viewer beside it
	cd web && npx tsc --noEmit && npx vite build --logLevel warn && \
	  npx vite build -c vite.widget.config.ts --mode embed --logLevel warn && npx vite build -c vite.widget.config.ts --mode widget --logLevel warn

wheel: setup web ## a wheel carrying the web client, into dist/ (pip install it anywhere)
	$(VENV)/bin/maturin build --release -q -o dist

demo: extension web ## build the sample CT's view samples, render PNGs of a few views, serve the browser client
	$(PY) -m pixelray.demo

test-rust: check-rust ## Rust unit, property and oracle tests; the core's unit tests again on the scalar path (PIXELRAY_SIMD=scalar)
	cargo test --release -p pixelray-core -p pixelray-oracle
	PIXELRAY_SIMD=scalar cargo test --release -p pixelray-core --lib

test-python: extension web ## Python tests (readers, store, CLI, server, every mode vs oracle, goldens, the client in Chromium)
	$(PY) -m pytest

test-web: web ## web unit tests (vitest)
	cd web && npx vitest run

test: test-rust test-web test-python ## every test

goldens: extension ## regenerate the golden cases in testdata/ and web/src/registry.json from the Rust reference
	$(PY) testdata/generate.py

goldens-check: extension ## regenerate the goldens into a temporary folder and compare them with testdata/ (writes nothing)
	$(PY) testdata/generate.py --check

bench: extension ## benchmarks (installs VTK into $(BENCH_VENV)); writes bench/results/*.json and bench/RESULTS.md
	# VTK, the renderer the benchmarks compare with, runs in its own environment: it is no
	# dependency of pixelray's, so pyproject.toml does not list it.
	test -x $(BENCH_VENV)/bin/python || python3 -m venv $(BENCH_VENV)
	$(BENCH_VENV)/bin/pip install -q "vtk>=9.7,<9.8" numpy
	VIRTUAL_ENV=$(abspath $(VENV)) $(VENV)/bin/maturin develop --release -q -E test,bench
	$(PY) bench/run.py --vtk-python $(BENCH_VENV)/bin/python

docs-screenshots: ## copy the user guide's screenshots (written by the browser tests into out/docs-screenshots/) into docs/img/
	@test -d out/docs-screenshots || { echo "run the browser tests first (make test-python)"; exit 2; }
	mkdir -p docs/img && cp out/docs-screenshots/*.png docs/img/

lint: ## clippy and rustfmt check
	cargo clippy --release -p pixelray-core -p pixelray-oracle -p pixelray-py -- -D warnings
	cargo fmt --check

clean: ## remove build outputs
	rm -rf target out $(VENV) $(BENCH_VENV) web/node_modules web/dist python/pixelray/web dist
