PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install test test-slow lint bench reproduce smoke codegen docs clean chromium cc

# uv (from PyPI) resolves and installs the same requirements as pip in a fraction of the time;
# plain pip is the fallback wherever uv cannot be had. No bytecode is compiled at install time:
# compiling all of site-packages (100,000 files, most of them never imported) took 39 of the 47 s
# of a fresh install. Instead every command below lets Python write the .pyc of what it imports
# (unexport: a PYTHONDONTWRITEBYTECODE of the caller's shell would make every process compile
# numpy, scipy, pandas and numba from source again, ~4 s a process).
unexport PYTHONDONTWRITEBYTECODE

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	( $(BIN)/pip install -q uv && \
	  $(BIN)/uv pip install -q --python $(BIN)/python -e '.[dev]' ) || \
	  $(BIN)/pip install --no-compile -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check ballplate_cli tests benchmarks
	$(BIN)/lint-imports

# Two processes (pytest-xdist), whole test files to each, so a file's compiled kernels and
# module fixtures stay in one process.
test: $(STAMP) lint cc
	$(BIN)/python -m compileall -q ballplate_cli tests >/dev/null
	$(BIN)/pytest -q -n 2 --dist loadfile

test-slow: $(STAMP) chromium cc
	$(BIN)/pytest -q -m slow

# Headless Chromium for the report.html browser test (tests/test_report_html.py, in test-slow),
# from the system packages; does nothing when it is already installed. Without root it only
# warns: the test then skips locally, and fails under CI=true.
chromium:
	@command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1 || \
	{ if [ "$$(id -u)" = 0 ]; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; \
	  else echo "chromium is missing and this is not root: the browser test will be skipped"; fi; }

# A C compiler for the export tests (tests/test_export.py compiles the exported controller),
# from the system packages; does nothing when one is installed. Without root it only warns: the
# tests then skip locally, and fail under CI=true.
cc:
	@command -v cc >/dev/null 2>&1 || command -v gcc >/dev/null 2>&1 || command -v clang >/dev/null 2>&1 || \
	{ if [ "$$(id -u)" = 0 ]; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq gcc libc6-dev; \
	  else echo "no C compiler and this is not root: the export tests will be skipped"; fi; }

bench: $(STAMP)
	$(BIN)/python -m benchmarks

reproduce: $(STAMP)
	$(BIN)/ballplate study studies/chapter4.yaml studies/appendix_a.yaml --out results
	@echo "Reports: results/chapter4/report.md and results/appendix_a/report.md"

smoke: $(STAMP)
	$(BIN)/ballplate study studies/smoke.yaml --out results/smoke

codegen: $(STAMP)
	$(BIN)/python -m ballplate_cli.model.codegen

# The documentation site (mkdocs.yml, pages in docs/) into site/; --strict makes every warning
# (a broken link, a docstring mkdocstrings cannot render) an error. The config reference is
# generated from the pydantic schema at build time (docs/hooks.py).
docs: $(STAMP)
	$(BIN)/mkdocs build --strict --site-dir site

clean:
	rm -rf $(VENV) results .pytest_cache site
