# Two entry points, both idempotent from a fresh clone: `make demo` and `make test`.
SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
STAMP := $(VENV)/.installed
PYTHON ?= python3

.PHONY: demo test setup sysdeps lint bench bench-all clean

demo: setup
	$(VENV)/bin/t2b demo -o demo_out

test: setup
	$(PY) -m pytest tests

setup: sysdeps $(STAMP)

# espeak-ng (phonemizer backend) and ffmpeg (video muxing) come from apt; so do flite and
# wordnet-base, the teacher voice and text source of the demo recipe (its tests use them),
# chromium (the viewer's real-browser test, driven by Playwright) and nodejs + npm (the test
# that reads our BVH with three.js' BVHLoader).
sysdeps:
	@missing=""; \
	command -v espeak-ng >/dev/null 2>&1 || missing="$$missing espeak-ng"; \
	command -v ffmpeg >/dev/null 2>&1 || missing="$$missing ffmpeg"; \
	command -v flite >/dev/null 2>&1 || missing="$$missing flite"; \
	test -f /usr/share/wordnet/data.noun || missing="$$missing wordnet-base"; \
	command -v chromium >/dev/null 2>&1 || missing="$$missing chromium"; \
	command -v node >/dev/null 2>&1 || missing="$$missing nodejs"; \
	command -v npm >/dev/null 2>&1 || missing="$$missing npm"; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = "0" ]; then \
	    echo "installing system packages:$$missing"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null || exit 1; \
	  else \
	    echo "missing system packages:$$missing. Run: sudo apt-get update && sudo apt-get install -y$$missing"; exit 1; \
	  fi; \
	fi

# torch first, pinned to the CPU build on disk, so pip never resolves a CUDA build.
$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q torch==2.13.0
	$(PIP) install -q -e '.[dev]'
	@touch $(STAMP)

lint: setup
	$(VENV)/bin/ruff check text2behaviour tests benchmarks recipes

# Performance summary table (docs/performance.md); bench-all runs every benchmark script.
bench: setup
	$(PY) benchmarks/summary.py

bench-all: setup
	for f in benchmarks/[a-z]*.py; do [ "$$f" = benchmarks/summary.py ] || $(PY) $$f || exit 1; done

clean:
	rm -rf $(VENV) demo_out .pytest_cache
