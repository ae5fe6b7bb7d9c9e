PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install test test-slow lint bench reproduce smoke codegen clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip >/dev/null
	$(BIN)/pip install -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check ballplate_cli tests benchmarks

test: $(STAMP) lint
	$(BIN)/pytest -q

test-slow: $(STAMP)
	$(BIN)/pytest -q -m slow

bench: $(STAMP)
	$(BIN)/python -m benchmarks

reproduce: $(STAMP)
	$(BIN)/ballplate study studies/chapter4.yaml --out results/chapter4
	$(BIN)/ballplate study studies/appendix_a.yaml --out results/appendix_a
	@echo "Reports: results/chapter4/report.md and results/appendix_a/report.md"

smoke: $(STAMP)
	$(BIN)/ballplate study studies/smoke.yaml --out results/smoke

codegen: $(STAMP)
	$(BIN)/python -m ballplate_cli.model.codegen

clean:
	rm -rf $(VENV) results .pytest_cache
