# pixelray entry points. `make help` lists them.
SHELL := /bin/bash
VENV  ?= .venv
PY    := $(VENV)/bin/python
PIP   := $(VENV)/bin/pip
STAMP := $(VENV)/.deps-stamp
BENCH_VENV ?= .venv-bench

.PHONY: help setup extension web demo docs-screenshots test test-rust test-python test-web goldens goldens-check bench lint clean

help: ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | sed 's/:.*## /\t/' | column -t -s "$$(printf '\t')"

$(STAMP): pyproject.toml
	@command -v cargo >/dev/null || { echo "cargo is missing: run .ci/run or install Rust"; exit 1; }
	python3 -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q "maturin>=1.9,<2" numpy "zarr>=3.1,<4" "numcodecs>=0.14" dask distributed rich pillow pynrrd nibabel tifffile h5py "starlette>=1.0" "uvicorn>=0.30" "httptools>=0.6" "uvloop>=0.19" pytest mypy httpx2 "hypothesis>=6.100"
	touch $(STAMP)

setup: $(STAMP) ## create the virtual environment with every dependency

extension: setup ## build the Rust extension into the virtual environment
	$(VENV)/bin/maturin develop --release -q

WEB_STAMP := web/node_modules/.install-stamp
$(WEB_STAMP): web/package.json web/package-lock.json
	@command -v npm >/dev/null || { echo "npm is missing: run .ci/run or install Node.js"; exit 1; }
	cd web && npm ci --no-audit --no-fund --loglevel=error
	touch $(WEB_STAMP)

web: $(WEB_STAMP) ## build the web client into web/dist
	cd web && npx tsc --noEmit && npx vite build --logLevel warn

demo: extension web ## build the sample CT's view samples, render PNGs of a few views, serve the browser client
	$(PY) -m pixelray.demo

test-rust: ## Rust unit, property and oracle tests; the core's unit tests again on the scalar path (PIXELRAY_SIMD=scalar)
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
	test -x $(BENCH_VENV)/bin/python || python3 -m venv $(BENCH_VENV)
	$(BENCH_VENV)/bin/pip install -q "vtk>=9.7,<9.8" numpy
	$(VENV)/bin/pip install -q "matplotlib>=3.8" "hdf5plugin>=5"
	$(PY) bench/run.py --vtk-python $(BENCH_VENV)/bin/python

docs-screenshots: ## copy the user guide's screenshots (written by the browser tests into out/docs-screenshots/) into docs/img/
	@test -d out/docs-screenshots || { echo "run the browser tests first (make test-python)"; exit 2; }
	mkdir -p docs/img && cp out/docs-screenshots/*.png docs/img/

lint: ## clippy and rustfmt check
	cargo clippy --release -p pixelray-core -p pixelray-oracle -p pixelray-py -- -D warnings
	cargo fmt --check

clean: ## remove build outputs
	rm -rf target out $(VENV) $(BENCH_VENV) web/node_modules web/dist
