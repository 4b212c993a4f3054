"""The embedded default models (text2behaviour/assets/models, built by recipes/demo): they load,
read a 2,000-character paragraph to the end with every token attended, and `t2b demo` writes
four synchronous files with them."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from text2behaviour.pipeline.registry import installed_models

SENTENCES = [
    "The committee met on a grey Tuesday morning to discuss the new bridge.",
    "Nobody expected the budget to be approved so quickly.",
    "She walked along the river, counting the boats that passed her.",
    "A small dog barked at every bicycle on the road.",
    "We planted tomatoes, beans and a row of sunflowers behind the house.",
    "The old clock in the hall had stopped at a quarter past seven.",
    "He wrote long letters to his sister every winter.",
    "The museum opens early on weekends, but it closes before dinner.",
    "Heavy rain flooded the lower fields for most of the week.",
    "They argued about the map until the sun went down.",
]


def _paragraph(chars: int = 2000) -> str:
    out, k = [], 0
    while len(" ".join(out)) < chars:
        s = SENTENCES[k % len(SENTENCES)]
        out.append(s if k % 4 != 3 else "Um, " + s[0].lower() + s[1:] + " [breath]")
        k += 1
    return " ".join(out)


@pytest.fixture(scope="module")
def tts():
    from text2behaviour.tts.inference import TTS

    shipped = {m["kind"]: m for m in installed_models() if "assets" in str(m["path"])}
    if "tts" not in shipped:
        pytest.skip("no shipped TTS model in this checkout")
    return TTS.from_artifact(shipped["tts"]["path"])


def test_shipped_tts_reads_a_2000_character_paragraph(tts):
    text = _paragraph()
    assert len(text) >= 2000
    out = tts.synthesize(text)
    assert out.finished, [c for c in out.chunks if not c["finished"]]
    assert len(out.chunks) >= 10 and all(c["coverage"] == 1.0 for c in out.chunks)
    spoken = [t for t in out.tokens if t["kind"] in ("phone", "breath", "filler")]
    starts = np.array([t["start"] for t in spoken])
    assert (np.diff(starts) >= -1e-9).all()  # read in order
    assert all(t["end"] > t["start"] for t in out.tokens if t["kind"] in ("breath", "filler"))
    assert 0.03 < out.duration_s / len(text) < 0.15  # seconds per character: neither skipped nor babbling on


def test_make_demo_writes_four_synchronous_files(tmp_path):
    from text2behaviour.cli import app
    from text2behaviour.core.audio import audio_info
    from text2behaviour.gesture.bvh import read_bvh

    r = CliRunner().invoke(app, ["demo", "-o", str(tmp_path)])
    assert r.exit_code == 0, r.output
    rec = json.loads((tmp_path / "demo.json").read_text())
    bvh = read_bvh(tmp_path / "demo.bvh")
    assert bvh.n_frames == round(audio_info(tmp_path / "demo.wav")["duration_s"] * bvh.fps)
    assert (tmp_path / "demo.mp4").stat().st_size > 0
    assert rec["models"]["tts"]["arch"] == "durations" and rec["models"]["tts"]["train_step"] > 0
    kinds = {t["kind"] for t in rec["tokens"]}
    assert {"breath", "filler"} <= kinds


def test_shipped_speech_is_intelligible():
    """pocketsphinx reads the shipped TTS (through Griffin-Lim) on ten sentences that are not
    in its training corpus. Measured with the step-1000 durations model: 15.7 % WER on 15
    held-out sentences vs the teacher's 11.8 %; the previous attention model: ~89 %."""
    from text2behaviour.evaluation.asr import norm_words, transcribe, wer
    from text2behaviour.pipeline.synthesizer import Synthesizer
    from text2behaviour.tts import align

    if not align.available():
        pytest.skip("pocketsphinx is not installed")
    s = Synthesizer.load(need=("tts", "vocoder"))
    refs, hyps = [], []
    for text in SENTENCES:
        sp = s.speak(text)
        refs.append(" ".join(norm_words(text)))
        hyps.append(transcribe(sp.wav, sp.sample_rate))
    assert wer(refs, hyps) < 0.35, list(zip(refs, hyps, strict=True))


def test_shipped_gesture_model_carries_a_fitted_style_calibration():
    """The shipped map (recipes/demo/calibrate_style.py) covers every control, has temperature
    factors that leave the median request alone, and leaves the neutral input to unstyled output."""
    from pathlib import Path

    from text2behaviour.gesture.inference import GestureModel

    path = Path(__file__).resolve().parents[2] / "text2behaviour" / "assets" / "models" / "gesture-demo.safetensors"
    if not path.is_file():
        pytest.skip("no shipped gesture model in this checkout")
    g = GestureModel.from_artifact(path)
    cal = g.calibration
    assert cal is not None and cal.names == g.style_names
    assert cal.levels[0] == 0 and cal.levels[-1] == 1
    assert cal.temperature is not None  # the session-7 map (docs/MODEL_CARD.md) has temperature factors
    # lower temperatures only towards the ends, never at the median request
    assert np.all((cal.temperature > 0) & (cal.temperature <= 1))
    assert [float(cal.temperature_factor(n, 0.5)) for n in cal.names] == [1.0] * len(cal.names)
    assert g.temperature_factor({"speed": 0.5}) == 1.0
    # and below 1 somewhere towards the ends (where the default temperature is not clean enough)
    assert min(g.temperature_factor({n: q}) for n in cal.names for q in (0.0, 0.1, 0.9, 1.0)) < 1.0
    assert cal.info["command"].startswith("recipes/demo/calibrate_style.py")
    assert "gesture-heldout.txt" in cal.info["command"]  # fitted away from the evaluation's utterances
    assert g._style_inputs(1, None, "quantile", None).tolist() == [[0.0] * len(g.style_names)]
    from text2behaviour.gesture.describe import describe_file, format_description

    d = describe_file(path)
    assert d["style_temperature_factors"] is True and "with temperature factors" in format_description(d)


def test_shipped_gesture_model_moves_with_the_speech():
    """The shipped speech timing (recipes/demo/calibrate_timing.py, fitted on training clips) makes
    the hands faster in speech than in pauses and their speed follow the loudness, on the five
    LibriVox readings and two `t2b tts` texts of three sentences no training saw; the same model with the timing
    off (timing=0) does so far less."""
    from pathlib import Path

    from text2behaviour.core.audio import read_audio
    from text2behaviour.evaluation import mos
    from text2behaviour.evaluation.timing_report import set_timing
    from text2behaviour.gesture.inference import GestureModel

    path = Path(__file__).resolve().parents[2] / "text2behaviour" / "assets" / "models" / "gesture-demo.safetensors"
    clips = mos.librivox_clips()
    if not path.is_file() or not clips:
        pytest.skip("no shipped gesture model or no LibriVox clips in this checkout")
    g = GestureModel.from_artifact(path)
    t = g.timing
    assert t is not None and t.control == "speed" and t.gain > 0 and 0 < t.center < 1
    assert t.info["command"].startswith("recipes/demo/calibrate_timing.py")
    from text2behaviour.gesture.describe import describe_file, format_description

    d = describe_file(path)
    assert d["speech_timing"]["gain"] == t.gain and f"speech timing: speed moved by the speech, gain {t.gain:g}" in (
        format_description(d))
    from text2behaviour.pipeline.synthesizer import Synthesizer

    lines = (path.parents[3] / "recipes/demo/everyday.txt").read_text().splitlines()
    sents = [x.strip() for x in lines if x.strip() and not x.startswith("#")]
    s = Synthesizer.load(need=("tts", "vocoder"))
    # texts of three sentences: their pauses (between sentences) are what a single sentence lacks
    texts = [" ".join(sents[i:i + 3]) for i in (0, 3)]
    recs = [read_audio(p) for p, _ in clips] + [((sp := s.speak(x)).wav, sp.sample_rate) for x in texts]
    stats = {}
    for gain in (None, 0.0):
        pairs = [(g.to_bvh(x), w, sr) for k, (w, sr) in enumerate(recs)
                 for x in g.sample(w, sr, seed=3 * k, n_samples=3, timing=gain)]
        stats[gain] = set_timing(pairs)
    on, off = stats[None], stats[0.0]
    assert on["speech_pause_ratio"] >= 1.2 and on["speech_pause_ratio"] > off["speech_pause_ratio"] + 0.2, (on, off)
    # short clips (3-8 s: their edges weigh in r) and 27 files: measured +0.16 against +0.03
    assert on["r0"] > off["r0"] + 0.1, (on["r0"], off["r0"])


def test_speech_timing_flag_reaches_the_shipped_gesture_model(tmp_path):
    """`t2b synth --speech-timing 0` is the model without the timing (another motion than the
    default's, recorded in NAME.json); a bad gain is one line, exit 2."""
    import json
    from pathlib import Path

    from typer.testing import CliRunner

    from text2behaviour.cli import app
    from text2behaviour.gesture.bvh import read_bvh

    if not (Path(__file__).resolve().parents[2] / "text2behaviour/assets/models/gesture-demo.safetensors").is_file():
        pytest.skip("no shipped gesture model in this checkout")
    runner, text = CliRunner(), "Well, hello there. [pause=1] It is a fine day."
    motions = {}
    for gain in (None, "0"):
        out = tmp_path / f"g{gain}"
        r = runner.invoke(app, ["synth", text, "-o", str(out), "--no-video", "--seed", "4"]
                          + ([] if gain is None else ["--speech-timing", gain]))
        assert r.exit_code == 0, r.output
        motions[gain] = read_bvh(out / "utt.bvh").motion
        assert json.loads((out / "utt.json").read_text())["options"]["speech_timing"] == (
            None if gain is None else 0.0)
    assert motions[None].shape == motions["0"].shape and np.abs(motions[None] - motions["0"]).max() > 1.0
    r = runner.invoke(app, ["synth", text, "-o", str(tmp_path / "bad"), "--speech-timing", "-1"])
    assert r.exit_code == 2 and "--speech-timing" in r.output and "Traceback" not in r.output
