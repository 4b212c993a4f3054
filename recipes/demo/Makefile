# Demo corpus recipe. Run from the repository root:  make -C recipes/demo speech
# (HOURS=2 JOBS=1 by default; the build resumes where it stopped).
ROOT := $(abspath $(dir $(lastword $(MAKEFILE_LIST)))/../..)
PY := $(ROOT)/.venv/bin/python
HOURS ?= 2
JOBS ?= 1
SPEECH_OUT ?= $(ROOT)/data/demo/speech

.PHONY: speech speech-sample speech-deps speech-eval-deps speech-teachers speech-heldout-wer

# ---- speech (teacher: flite cmu_us_rms; text: WordNet 3.0 examples)
speech-deps:  # the top-level Makefile installs flite and wordnet-base with the other apt packages
	@$(MAKE) -s -C $(ROOT) sysdeps

# pocketsphinx (BSD-2-Clause, ships its en-us model) is only for measuring WER.
speech-eval-deps:
	@$(PY) -c "import pocketsphinx" 2>/dev/null || $(ROOT)/.venv/bin/pip install -q 'pocketsphinx>=5'

speech: speech-deps
	$(PY) $(ROOT)/recipes/demo/make_speech.py --out $(SPEECH_OUT) --hours $(HOURS) --seed 0 --jobs $(JOBS)

speech-sample: speech-deps
	$(PY) $(ROOT)/recipes/demo/make_speech.py --out $(ROOT)/data/demo/speech_sample --hours 0.0834 --seed 0 --jobs 1

# the teacher comparison; festival voices are optional extras for it only
speech-teachers: speech-deps speech-eval-deps
	@echo "optional candidates: apt-get install -y festival festvox-us-slt-hts festvox-kallpc16k espeak-ng"
	$(PY) $(ROOT)/recipes/demo/compare_teachers.py --n 60 --seed 11

speech-heldout-wer: speech-deps speech-eval-deps
	$(PY) $(ROOT)/recipes/demo/heldout_wer.py --heldout $(SPEECH_OUT)/heldout.txt
