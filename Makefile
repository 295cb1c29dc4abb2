VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: demo test browser voices

$(VENV)/.installed: pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test,cluster,docs,encoder]"
	$(PY) -m avmap.app.kernels
	touch $@

# Headless Chromium for the report's browser test and screenshots (Debian packages; needs
# root: elsewhere the browser test skips and says so, and the screenshots are left out).
browser:
	@command -v chromium >/dev/null && command -v chromedriver >/dev/null || \
	{ [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
	   chromium chromium-driver) >/dev/null 2>&1 && echo "installed chromium" || \
	  echo "chromium not installed (needs root and apt-get): the browser test will skip"; }

# Festival and its voices built from people's recordings, for the demo's speakers gus, fay and
# hal (Debian packages; needs root: elsewhere the demo leaves those speakers out and says so).
FESTIVAL_VOICES := festvox-us-slt-hts festvox-kdlpc16k festvox-kallpc16k
voices:
	@command -v festival >/dev/null && [ -d /usr/share/festival/voices/us/cmu_us_slt_arctic_hts ] && \
	  [ -d /usr/share/festival/voices/english/ked_diphone ] && \
	  [ -d /usr/share/festival/voices/english/kal_diphone ] || \
	{ [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
	   festival $(FESTIVAL_VOICES)) >/dev/null 2>&1 && echo "installed festival voices" || \
	  echo "festival voices not installed (needs root and apt-get): the demo leaves out the speakers who use them"; }

# Run the whole pipeline on the demo corpus; outputs in results/.
demo: $(VENV)/.installed browser voices
	$(VENV)/bin/snakemake --cores 2

# Run the test suite (fast tests plus one small end-to-end pipeline run).
test: $(VENV)/.installed browser voices
	$(PY) -m pytest -q
