# Two entry points, both idempotent from a fresh clone: `make demo` and `make test`.
SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
STAMP := $(VENV)/.installed
PYTHON ?= python3

.PHONY: demo test setup sysdeps lint bench clean

demo: setup
	$(VENV)/bin/t2b demo -o demo_out

test: setup
	$(PY) -m pytest tests

setup: sysdeps $(STAMP)

# espeak-ng (phonemizer backend) and ffmpeg (video muxing) come from apt; so do flite,
# festival + festvox-us-slt-hts (the demo recipe's teacher voice: docs/DECISIONS.md) and
# wordnet-base (its text source); the recipe's tests use them; and
# pocketsphinx-testdata, whose five LibriVox clips are the real-speech yardstick of the
# naturalness tests and the vocoder benchmark.
sysdeps:
	@missing=""; \
	command -v espeak-ng >/dev/null 2>&1 || missing="$$missing espeak-ng"; \
	command -v ffmpeg >/dev/null 2>&1 || missing="$$missing ffmpeg"; \
	command -v flite >/dev/null 2>&1 || missing="$$missing flite"; \
	command -v festival >/dev/null 2>&1 || missing="$$missing festival"; \
	test -d /usr/share/festival/voices/us/cmu_us_slt_arctic_hts || missing="$$missing festvox-us-slt-hts"; \
	test -f /usr/share/wordnet/data.noun || missing="$$missing wordnet-base"; \
	test -f /usr/share/pocketsphinx/test/data/librivox/transcription || missing="$$missing pocketsphinx-testdata"; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = "0" ]; then \
	    echo "installing system packages:$$missing"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null || exit 1; \
	  else \
	    echo "missing system packages:$$missing. Run: sudo apt-get update && sudo apt-get install -y$$missing"; exit 1; \
	  fi; \
	fi

# torch first, pinned to the CPU build on disk, so pip never resolves a CUDA build.
# Distill-MOS (the naturalness measure of the eval tools) without its declared dependencies:
# they would pull a torchaudio built for another torch, and the predictor needs none of them
# (text2behaviour/evaluation/mos.py).
$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q torch==2.13.0
	$(PIP) install -q -e '.[dev]'
	$(PIP) install -q --no-deps distillmos==0.9.1 xls-r-sqa==0.1.0
	@touch $(STAMP)

lint: setup
	$(VENV)/bin/ruff check text2behaviour tests benchmarks recipes

bench: setup
	for f in benchmarks/*.py; do $(PY) $$f || exit 1; done

clean:
	rm -rf $(VENV) demo_out .pytest_cache
