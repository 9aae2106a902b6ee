VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: setup test lint evaluate bench docs ci

$(VENV)/bin/armbench: pyproject.toml
	python3 -m venv $(VENV) && $(VENV)/bin/pip install -q torch==2.13.0 -e ".[dev]"

setup: $(VENV)/bin/armbench

test: setup
	$(VENV)/bin/pytest

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy

evaluate: setup
	$(VENV)/bin/armbench evaluate

bench: setup
	$(PY) benchmarks/env_throughput.py

docs: setup
	$(VENV)/bin/pip install -q -e ".[docs]"
	$(VENV)/bin/sphinx-build -W -b html docs docs/_build/html

ci:
	bash .ci/run
