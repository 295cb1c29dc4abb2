VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: demo test

$(VENV)/.installed: pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test,cluster]"
	touch $@

# Run the whole pipeline on the demo corpus; outputs in results/.
demo: $(VENV)/.installed
	$(VENV)/bin/snakemake --cores 2

# Run the test suite (fast tests plus one small end-to-end pipeline run).
test: $(VENV)/.installed
	$(PY) -m pytest -q
