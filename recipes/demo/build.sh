#!/usr/bin/env bash
# Builds the embedded default models from nothing but what this machine installs:
#   speech corpus -> motion corpus -> prepare -> train TTS + gesture -> export -> evaluate.
# Every stage is resumable: rerun the same command after any interruption.
#
#   bash recipes/demo/build.sh [stage ...]      stages: speech motion prepare train-tts train-tts-pitch
#                                               train-gesture export harmonics tts-mels train-refiner
#                                               attach-refiner calibrate calibrate-timing
#                                               (train-tts-anchor, train-tts-contour: optional)
#                                               evaluate
#                                               (and train-tts-80, train-tts-attention: earlier default TTSs, for comparison;
#                                               train-vocoder + export-vocoder: the Vocos-style neural vocoder, hours;
#                                               tts-mels + finetune-vocoder: fine-tune it on the TTS's own mels;
#                                               voice-slt: the second voice, RHVoice slt, corpus to artifact;
#                                               slt-refiner: its mel refiner, measured worse, to a copy;
#                                               slt-from-bdl: slt trained from the bdl artifact's weights, measured
#                                               no better, to a copy)
#   TEACHER=piper-joe bash recipes/demo/build.sh speech   the teacher voice (recipes/demo/teachers.py, docs/DECISIONS.md)
#   TTS_STEPS=20000 GESTURE_STEPS=10000 bash recipes/demo/build.sh train-tts
#   DEC_CHANNELS=288 TTS_RUN=runs/demo/tts-w288 PITCH_RUN=runs/demo/tts-pitch-w288 bash recipes/demo/build.sh \
#       train-tts train-tts-pitch          a wider decoder, warm-started as the shipped model was
#   bash recipes/demo/build.sh train-tts-wide   the wider decoder in one run (tts_wide.toml; measured no better, docs/tts.md)
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=.venv/bin/python
T2B=.venv/bin/t2b
DATA=${DATA:-data/demo}
RUNS=${RUNS:-runs/demo}
MODELS=text2behaviour/assets/models
HOURS=${HOURS:-2}
TTS_CONFIG=${TTS_CONFIG:-recipes/demo/tts_fine.toml}
N_MELS=${N_MELS:-256}  # the mel bands the TTS predicts (docs/DECISIONS.md)
TTS_PREP=${TTS_PREP:-$DATA/tts-prep-$N_MELS}
TTS_RUN=${TTS_RUN:-$RUNS/tts-fine}
TTS_STEPS=${TTS_STEPS:-5000}  # train-tts's last step (the pitch model starts from it)
PITCH_RUN=${PITCH_RUN:-$RUNS/tts-pitch}
PITCH_STEPS=${PITCH_STEPS:-2500}  # train-tts-pitch: steps after the warm start (the shipped bdl model's)
ANCHOR_RUN=${ANCHOR_RUN:-$RUNS/tts-anchor}
CONTOUR_RUN=${CONTOUR_RUN:-$RUNS/tts-contour}
CONTOUR_STEPS=${CONTOUR_STEPS:-3000}  # train-tts-contour: steps after the warm start
ANCHOR_STEPS=${ANCHOR_STEPS:-1000}  # voice-slt's (and train-tts-anchor's) steps with the alignment anchors
ANCHOR=${ANCHOR:-1000}  # their penalty (loss.align_anchor; 10 was too weak to move slt's breaths)
ADV_WEIGHT=${ADV_WEIGHT:-0}  # the mel patch discriminator's weight (0: none)
DEC_CHANNELS=${DEC_CHANNELS:-192}  # the TTS decoder's width (train-tts, train-tts-pitch; 288: better early, equal at 7 500 steps, docs/tts.md)
WIDE_RUN=${WIDE_RUN:-$RUNS/tts-w288}  # train-tts-wide (tts_wide.toml: 288 channels, the pitch path, 7 500 steps)
ATT_STEPS=${ATT_STEPS:-10000}  # train-tts-attention: the previous default (attention) model
ATT_PHASE1_STEPS=${ATT_PHASE1_STEPS:-5548}  # its diagonal-guided phase; then the durations-guided phase
GESTURE_STEPS=${GESTURE_STEPS:-10000}  # the shipped gesture model's step (about 90 min on one thread)
GESTURE_HOLDOUT=${GESTURE_HOLDOUT:-40}
VOCODER_STEPS=${VOCODER_STEPS:-400000}
VOCODER_CONFIG=${VOCODER_CONFIG:-recipes/demo/vocoder.toml}  # or vocos.toml: the CPU-sized generator-only recipe
VOCODER_DATA=${VOCODER_DATA:-$DATA/speech/wavs}  # a folder of wavs, or of NAME.npy + NAME.wav pairs (tts-mels)
VOCODER_RUN=${VOCODER_RUN:-$RUNS/vocoder}
VOCODER_FT_STEPS=${VOCODER_FT_STEPS:-20000}  # finetune-vocoder: steps on the TTS's teacher-forced mels
TTS_MODEL=${TTS_MODEL:-$MODELS/tts-demo.safetensors}  # tts-mels: the TTS whose mels the vocoder will meet
REFINER_RUN=${REFINER_RUN:-$RUNS/refiner}  # train-refiner (benchmarks/mel_refiner_probe.py train; resumable)
REFINER_STEPS=${REFINER_STEPS:-10000}
REFINER_CHANNELS=${REFINER_CHANNELS:-192}  # 96 and 128 measured no better than none (docs/tts.md)
REFINER_TIMES=${REFINER_TIMES:-0.1,0.3}  # its Euler steps' flow times (2 steps: above 4 uniform ones at half the cost; docs/tts.md)
REFINER_OUT=${REFINER_OUT:-$TTS_MODEL}  # attach-refiner's artifact: the TTS's own, rewritten in float16 with the refiner
SLT_REFINER_RUN=${SLT_REFINER_RUN:-runs/slt/refiner}
TEACHER=${TEACHER:-}   # empty: the recipe default (teachers.DEFAULT_TEACHER)
THREADS=${THREADS:-1}   # per training job; the two trainings can run side by side on 2 cores
SLT_DATA=${SLT_DATA:-data/slt}  # voice-slt: the second voice's corpus and run
SLT_RUN=${SLT_RUN:-runs/slt/tts-fine}
SLT_PITCH_RUN=${SLT_PITCH_RUN:-runs/slt/tts-pitch}
SLT_ANCHOR_RUN=${SLT_ANCHOR_RUN:-runs/slt/tts-anchor}
SLT_PITCH_STEPS=${SLT_PITCH_STEPS:-2500}  # voice-slt: its pitch run's steps
SLT_ADAPT_RUN=${SLT_ADAPT_RUN:-runs/slt/tts-from-bdl}  # slt-from-bdl: slt trained from the bdl artifact's weights
SLT_ADAPT_STEPS=${SLT_ADAPT_STEPS:-5000}
SLT_ADAPT_OUT=${SLT_ADAPT_OUT:-$RUNS/tts-demo-slt-from-bdl.safetensors}

stage_speech()  {
  case "${TEACHER:-rhvoice-bdl}" in rhvoice-*) make -s rhvoice ;; esac  # Debian non-free: installed on demand
  $PY recipes/demo/make_speech.py --out "$DATA/speech" --hours "$HOURS" --seed 0 --jobs 1 ${TEACHER:+--teacher "$TEACHER"}
}
# the last GESTURE_HOLDOUT utterances get no motion: unseen natural speech for evaluate-gesture
stage_motion()  { $PY recipes/demo/make_motion.py --speech "$DATA/speech" --out "$DATA/gesture" --fps 20 --seed 0 \
  --holdout "$GESTURE_HOLDOUT"; }
prepare_tts() { $T2B prepare tts "$DATA/speech" -o "$TTS_PREP" --n-mels "$N_MELS"; }  # resumable: adds what is missing (pitch/)
stage_prepare() {
  [ -f "$DATA/tts-prep/manifest.jsonl" ] || $T2B prepare tts "$DATA/speech" -o "$DATA/tts-prep"
  prepare_tts
  [ -f "$DATA/gesture-prep/manifest.jsonl" ] || $T2B prepare gesture "$DATA/gesture" -o "$DATA/gesture-prep" \
    --config recipes/demo/gesture_data.toml
}
# The shipped TTS: the non-attentive model on the 256-band mel (tts_fine.toml, docs/DECISIONS.md),
# with the mel patch discriminator at ADV_WEIGHT (0: the regression losses alone), one phase.
stage_train_tts() {
  OMP_NUM_THREADS=$THREADS $T2B train tts --config "$TTS_CONFIG" --data "$TTS_PREP" --run "$TTS_RUN" \
    --set train.max_steps="$TTS_STEPS" --set train.num_threads="$THREADS" --set loss.adv_weight="$ADV_WEIGHT" \
    --set voice="'bdl'" --set model.dec_channels="$DEC_CHANNELS"
}
stage_train_tts_wide() {
  OMP_NUM_THREADS=$THREADS $T2B train tts --config recipes/demo/tts_wide.toml --data "$TTS_PREP" --run "$WIDE_RUN" \
    --set train.num_threads="$THREADS"
}
# The explicit F0 path (tts_pitch.toml): train-tts's model warm-started with a per-token pitch predictor
stage_train_tts_pitch() {
  OMP_NUM_THREADS=$THREADS $T2B train tts --config recipes/demo/tts_pitch.toml --data "$TTS_PREP" --run "$PITCH_RUN" \
    --set train.max_steps="$PITCH_STEPS" --set train.num_threads="$THREADS" --set voice="'bdl'" \
    --set model.dec_channels="$DEC_CHANNELS" --set init_from="'$TTS_RUN/$(printf 'ckpt-%08d.pt' "$TTS_STEPS")'"
}
# Optional, not shipped for bdl: the annotated breaths, fillers and pauses as alignment anchors (docs/tts.md
# "Anchors"), from the pitch run (measured: realistic fillers, Distill-MOS 2.92 vs 2.99: docs/MODEL_CARD.md)
stage_train_tts_anchor() {
  OMP_NUM_THREADS=$THREADS $T2B train tts --config recipes/demo/tts_pitch.toml --data "$TTS_PREP" --run "$ANCHOR_RUN" \
    --set train.max_steps="$ANCHOR_STEPS" --set train.num_threads="$THREADS" --set voice="'bdl'" \
    --set loss.align_anchor="$ANCHOR" --set init_from="'$PITCH_RUN/$(printf 'ckpt-%08d.pt' "$PITCH_STEPS")'"
}
# Optional, being measured (issue 29): the pitch contour within tokens (docs/tts.md "Pitch contour"),
# warm-started from the pitch run
stage_train_tts_contour() {
  OMP_NUM_THREADS=$THREADS $T2B train tts --config recipes/demo/tts_contour.toml --data "$TTS_PREP" --run "$CONTOUR_RUN" \
    --set train.max_steps="$CONTOUR_STEPS" --set train.num_threads="$THREADS" --set voice="'bdl'" \
    --set train.keep_every=500 --set init_from="'$PITCH_RUN/$(printf 'ckpt-%08d.pt' "$PITCH_STEPS")'"
}
# The second voice (issue 29): RHVoice slt's corpus (breaths, fillers and pauses as bdl's), the
# same TTS recipe, its own artifact tts-demo-slt.safetensors (one model per voice: docs/DECISIONS.md).
# tts-demo-slt sorts before tts-demo, so the default voice stays bdl.
stage_voice_slt() {
  make -s rhvoice
  $PY recipes/demo/make_speech.py --out "$SLT_DATA/speech" --hours "$HOURS" --seed 0 --jobs 1 --teacher rhvoice-slt
  $T2B prepare tts "$SLT_DATA/speech" -o "$SLT_DATA/tts-prep-$N_MELS" --n-mels "$N_MELS"  # resumable
  OMP_NUM_THREADS=$THREADS $T2B train tts --config "$TTS_CONFIG" --data "$SLT_DATA/tts-prep-$N_MELS" --run "$SLT_RUN" \
    --set train.max_steps="$TTS_STEPS" --set train.num_threads="$THREADS" --set loss.adv_weight="$ADV_WEIGHT" \
    --set name="'tts-demo-slt'" --set voice="'slt'"
  OMP_NUM_THREADS=$THREADS $T2B train tts --config recipes/demo/tts_pitch.toml --data "$SLT_DATA/tts-prep-$N_MELS" \
    --run "$SLT_PITCH_RUN" --set train.max_steps="$SLT_PITCH_STEPS" --set train.num_threads="$THREADS" \
    --set name="'tts-demo-slt'" --set voice="'slt'" --set init_from="'$SLT_RUN/$(printf 'ckpt-%08d.pt' "$TTS_STEPS")'"
  # then the annotated breaths, fillers and pauses as alignment anchors: slt's aligner had given its
  # quiet breaths to the pauses beside them (docs/tts.md "Anchors")
  OMP_NUM_THREADS=$THREADS $T2B train tts --config recipes/demo/tts_pitch.toml --data "$SLT_DATA/tts-prep-$N_MELS" \
    --run "$SLT_ANCHOR_RUN" --set train.max_steps="$ANCHOR_STEPS" --set train.num_threads="$THREADS" \
    --set loss.align_anchor="$ANCHOR" --set name="'tts-demo-slt'" --set voice="'slt'" \
    --set init_from="'$SLT_PITCH_RUN/$(printf 'ckpt-%08d.pt' "$SLT_PITCH_STEPS")'"
  mkdir -p "$MODELS"
  $T2B export "$SLT_ANCHOR_RUN" -o "$MODELS/tts-demo-slt.safetensors" --half  # float16: measured no loss
}
# slt's own mel refiner, trained as bdl's on its own teacher-forced mels: measured worse (Distill-MOS
# 3.04 -> 2.93, WER 13.1 -> 9.7 %; docs/tts.md), so not part of voice-slt; written to a copy.
stage_slt_refiner() {
  (DATA=$SLT_DATA TTS_PREP=$SLT_DATA/tts-prep-$N_MELS TTS_MODEL=$MODELS/tts-demo-slt.safetensors
   REFINER_RUN=$SLT_REFINER_RUN REFINER_OUT=$RUNS/tts-demo-slt-refined.safetensors
   stage_tts_mels; stage_train_refiner; stage_attach_refiner)
}
# slt adapted from bdl (speaker adaptation): the shipped bdl TTS's weights (init_from an artifact:
# its refiner left out) trained on slt's corpus with the pitch path and the alignment anchors,
# SLT_ADAPT_STEPS steps, exported in float16 to a copy: measured no better than voice-slt's model
# (Distill-MOS 2.92 against 3.04; docs/tts.md "slt from bdl"). Needs voice-slt's corpus and the bdl artifact.
stage_slt_from_bdl() {
  OMP_NUM_THREADS=$THREADS $T2B train tts --config recipes/demo/tts_pitch.toml --data "$SLT_DATA/tts-prep-$N_MELS" \
    --run "$SLT_ADAPT_RUN" --set train.max_steps="$SLT_ADAPT_STEPS" --set train.num_threads="$THREADS" \
    --set train.keep_every=500 --set loss.align_anchor="$ANCHOR" --set name="'tts-demo-slt'" --set voice="'slt'" \
    --set init_from="'$MODELS/tts-demo.safetensors'"
  $T2B export "$SLT_ADAPT_RUN" -o "$SLT_ADAPT_OUT" --half
}
# The previous shipped TTS (80 bands, tts_durations.toml), for comparison.
stage_train_tts_80() {
  OMP_NUM_THREADS=$THREADS $T2B train tts --config recipes/demo/tts_durations.toml --data "$DATA/tts-prep" \
    --run "$RUNS/tts-durations" --set train.max_steps=7000 --set train.num_threads="$THREADS"
}
# The previous default, an attention Tacotron (tts.toml), for comparison: two phases, tts.toml as
# written up to ATT_PHASE1_STEPS (alignment under a diagonal guide; scheduled sampling to 0.5 from
# step 4750), then the guide follows expected token durations at constant weight, so that breaths
# and fillers get their real time in the attention instead of being crossed in one decoder step.
att_phase() {  # max_steps, extra --set overrides...
  local steps=$1; shift
  OMP_NUM_THREADS=$THREADS $T2B train tts --config recipes/demo/tts.toml --data "$DATA/tts-prep" --run "$RUNS/tts" \
    --set train.max_steps="$steps" --set train.num_threads="$THREADS" "$@"
}
stage_train_tts_attention() {
  local last
  last=$(ls "$RUNS/tts"/ckpt-*.pt 2>/dev/null | tail -1 | sed 's/.*ckpt-0*//; s/\.pt$//' || true)
  [ "${last:-0}" -ge "$ATT_PHASE1_STEPS" ] || att_phase "$ATT_PHASE1_STEPS"
  att_phase "$ATT_STEPS" --set loss.guided_prior=durations --set loss.guided_halflife=0 --set loss.guided_weight=1.0 \
    --set loss.guided_sigma=0.12
}
stage_train_gesture() {
  OMP_NUM_THREADS=$THREADS $T2B train gesture --config recipes/demo/gesture.toml --data "$DATA/gesture-prep" \
    --run "$RUNS/gesture" --set train.max_steps="$GESTURE_STEPS" --set train.num_threads="$THREADS"
}
# The neural vocoder on the teacher corpus (recipes/demo/vocoder.toml): long; resumes exactly.
stage_train_vocoder() {
  OMP_NUM_THREADS=$THREADS $T2B train vocoder --config "$VOCODER_CONFIG" --data "$VOCODER_DATA" \
    --run "$VOCODER_RUN" --set train.max_steps="$VOCODER_STEPS" --set train.num_threads="$THREADS"
}
# Ground-truth-aligned TTS mels: the TTS teacher-forced on every corpus recording, written as
# NAME.npy (its predicted mel) beside NAME.wav: the pairs layout finetune-vocoder trains on.
stage_tts_mels() {
  prepare_tts
  $T2B prepare vocoder-pairs "$TTS_PREP" --corpus "$DATA/speech" --model "$TTS_MODEL" -o "$DATA/vocoder-pairs"
}
# The learnt mel refiner (tts/refiner.py, docs/tts.md "A flow-matching mel refiner"): trained on
# tts-mels' teacher-forced pairs of the exported TTS, then attached to it (its tensors unchanged up to
# float16: the artifact is stored in half precision, measured no loss).
stage_train_refiner() {
  OMP_NUM_THREADS=$THREADS $PY benchmarks/mel_refiner_probe.py train --pairs "$DATA/vocoder-pairs" \
    --mels "$TTS_PREP/mels" --stats "$TTS_PREP/stats.json" --run "$REFINER_RUN" --steps "$REFINER_STEPS" \
    --sigma 0.3 --channels "$REFINER_CHANNELS"
}
stage_attach_refiner() {
  $PY recipes/demo/attach_refiner.py --tts "$TTS_MODEL" --checkpoint "$REFINER_RUN/last.pt" --times "$REFINER_TIMES" \
    --half --out "$REFINER_OUT"
}
# Fine-tunes the trained vocoder (VOCODER_RUN's latest checkpoint, exported once so that a resumed
# run starts from the same weights) to map the TTS's mels to the real audio.
stage_finetune_vocoder() {
  local ft="$VOCODER_RUN-ft"
  mkdir -p "$ft"
  [ -f "$ft/init.safetensors" ] || $T2B export "$VOCODER_RUN" -o "$ft/init.safetensors"
  OMP_NUM_THREADS=$THREADS $T2B train vocoder --config "$VOCODER_CONFIG" --data "$DATA/vocoder-pairs" --run "$ft" \
    --set init_from="'$ft/init.safetensors'" --set data_mode=pairs --set train.max_steps="$VOCODER_FT_STEPS" \
    --set train.num_threads="$THREADS"
}
# Not part of the default stages: it ships only if it beats Griffin-Lim (docs/vocoder.md).
stage_export_vocoder() { mkdir -p "$MODELS"; $T2B export "$VOCODER_RUN" -o "$MODELS/vocoder-demo.safetensors"; }
stage_export() {
  mkdir -p "$MODELS"
  $T2B export "$PITCH_RUN" -o "$MODELS/tts-demo.safetensors" --voice bdl  # train-tts-pitch's model
  $T2B export "$RUNS/gesture" -o "$MODELS/gesture-demo.safetensors"
}
# Griffin-Lim's harmonic sharpening per voice, by measurement (benchmarks/voice_quality.py with and
# without it, docs/vocoder.md "Harmonic sharpening"): bdl gains (Distill-MOS 2.99 -> 3.20, WER
# unchanged), slt does not (3.04 -> 2.95), so only bdl's artifact asks for it. After export.
stage_harmonics() {
  $PY recipes/demo/tts_griffinlim.py --model "$MODELS/tts-demo.safetensors" --harmonics on
}
# The style calibration map, fitted on training-side speech (never the held-out utterances the
# evaluation uses), with a lower sampling temperature where the default one cannot realise a level
# within 1.25x the neutral setting's hand jerk; written into the gesture artifact's metadata, its
# tensors unchanged. Both fits sample at 1 frame of output smoothing, as they were fitted for the
# shipped artifact: the default is 1.1 since the speech timing, and maps refitted at 1.1 measured
# worse (symmetry's extremes 1.47x the median's jerk; docs/gesture.md "Default temperature and smoothing").
FIT_SMOOTHING=${FIT_SMOOTHING:-1.0}
stage_calibrate() {
  $PY recipes/demo/calibrate_style.py --model "$MODELS/gesture-demo.safetensors" --recordings "$DATA/speech/wavs" \
    --exclude "$DATA/gesture-heldout.txt" --clips 4 --samples 2 --smoothing "$FIT_SMOOTHING" \
    --grid=-1,-0.75,-0.5,-0.25,0,0.25,0.5,0.75,1,1.25,1.5,1.75,2,2.25,2.5,2.75,3,3.25,3.5,3.75,4 \
    --temperature-factors 1,0.833,0.667,0.5,0.4,0.33 --max-jerk-ratio 1.25 --json docs/figures/style_calibration_demo.json
}
# The speech timing (gesture/timing.py): the gain and lead by which the speech's activity moves
# the speed control, fitted on 40 training clips against their own motion's timing; written into
# the gesture artifact's metadata, its tensors unchanged. After `calibrate`: the timing's requests
# go through the style map.
# voicing 0.5: a breath or noise in a pause is not speech, as the corpus motion has it (docs/gesture.md)
stage_calibrate_timing() {
  $PY recipes/demo/calibrate_timing.py --model "$MODELS/gesture-demo.safetensors" --corpus "$DATA/gesture" \
    --clips 40 --leads 0,2 --gains 0,0.45,0.6,0.65,0.7,0.75,0.9,1.2 --voicings 0.5 --smoothing "$FIT_SMOOTHING" \
    --json docs/figures/speech_timing_demo.json
}
stage_evaluate() { $PY recipes/demo/evaluate.py --data "$DATA" --models "$MODELS" --out docs/model_card_figures.json; }

stages=("$@")
[ ${#stages[@]} -gt 0 ] || stages=(speech motion prepare train-tts train-tts-pitch train-gesture export harmonics tts-mels
                                   train-refiner attach-refiner calibrate calibrate-timing evaluate)
for s in "${stages[@]}"; do
  echo "== $s"
  "stage_${s//-/_}"
done
