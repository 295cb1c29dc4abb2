VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: demo test browser

$(VENV)/.installed: pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test,cluster,docs]"
	$(PY) -m avmap.kernels
	touch $@

# Headless Chromium for the report's browser test and screenshots (Debian packages; needs
# root: elsewhere the browser test skips and says so, and the screenshots are left out).
browser:
	@command -v chromium >/dev/null && command -v chromedriver >/dev/null || \
	{ [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
	   chromium chromium-driver) >/dev/null 2>&1 && echo "installed chromium" || \
	  echo "chromium not installed (needs root and apt-get): the browser test will skip"; }

# Run the whole pipeline on the demo corpus; outputs in results/.
demo: $(VENV)/.installed browser
	$(VENV)/bin/snakemake --cores 2

# Run the test suite (fast tests plus one small end-to-end pipeline run).
test: $(VENV)/.installed browser
	$(PY) -m pytest -q
