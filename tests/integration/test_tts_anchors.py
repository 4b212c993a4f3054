"""Annotated breaths, fillers and pauses as alignment anchors (loss.align_anchor): prepare tts reads
the corpus's annotations.jsonl into the manifest, and training's alignment gives each anchored
token its annotated frames."""

import json
import sys
from pathlib import Path

import numpy as np
import soundfile as sf

sys.path.insert(0, str(Path(__file__).parent))
from tts_synthetic import synthetic_items  # noqa: E402

from text2behaviour.core.features import MelSpec  # noqa: E402
from text2behaviour.tts.data import TTSDataset, prepare, write_prepared  # noqa: E402
from text2behaviour.tts.text.frontend import FrontendConfig  # noqa: E402
from text2behaviour.tts.train import TTSTask, load_train_config  # noqa: E402


def test_prepare_reads_annotations_into_anchors(tmp_path):
    corpus = tmp_path / "corpus"
    (corpus / "wavs").mkdir(parents=True)
    sr = 22050
    texts = {"a": "So [breath] um, I see. [pause] Yes.", "b": "Uh, hello [breath] there.", "c": "Plain words."}
    for uid in texts:
        sf.write(corpus / "wavs" / f"{uid}.wav", (0.2 * np.sin(np.arange(2 * sr) * 0.05)).astype(np.float32), sr)
    (corpus / "metadata.csv").write_text("".join(f"{k}|{v}\n" for k, v in texts.items()), encoding="utf-8")
    notes = [{"id": "a", "events": [{"type": "breath", "start": 0.3, "end": 0.6},
                                    {"type": "filler", "token": "um", "start": 0.6, "end": 0.95},
                                    {"type": "pause", "start": 1.4, "end": 1.7}]},
             # b's annotation lacks its breath: the two do not match, so b trains without anchors
             {"id": "b", "events": [{"type": "filler", "token": "uh", "start": 0.0, "end": 0.3}]}]
    (corpus / "annotations.jsonl").write_text("".join(json.dumps(n) + "\n" for n in notes), encoding="utf-8")
    prepare(corpus, tmp_path / "prep", pitch=False)
    man = {m["id"]: m for m in map(json.loads, (tmp_path / "prep" / "manifest.jsonl").read_text().splitlines())}
    fps = MelSpec().fps
    got = man["a"]["anchors"]
    assert [man["a"]["tokens"][i] for i, _, _ in got] == ["[breath]", "[um]", "[pause]"]
    assert [(a, b) for _, a, b in got] == [(round(0.3 * fps), round(0.6 * fps)), (round(0.6 * fps), round(0.95 * fps)),
                                           (round(1.4 * fps), round(1.7 * fps))]
    assert "anchors" not in man["b"] and "anchors" not in man["c"]


def test_training_alignment_follows_the_anchors(tmp_path):
    """Synthetic data (each token a fixed spectrum for 2 + id % 3 frames): the breath token is
    anchored two frames past its true end. With align_anchor the training alignment gives it
    exactly the anchored frames; without, the aligner's own choice."""
    items = synthetic_items()
    it = items[0]
    n = it["tokens"].index("[breath]")
    from text2behaviour.tts.text.symbols import default_symbols

    table = default_symbols()
    frames = [2 + table.id(s) % 3 for s in it["tokens"]]
    start = sum(frames[:n])
    it["anchors"] = [[n, start, start + frames[n] + 2]]
    write_prepared(tmp_path / "data", items, MelSpec(), FrontendConfig())
    ds = TTSDataset(tmp_path / "data")
    assert ds.items[0]["anchors"] == it["anchors"]
    b = ds.collate([0, 1], 1)
    assert b["anchors"] == [it["anchors"], []]
    spans = {}
    for anchor in (0.0, 20.0):
        cfg = load_train_config(None, ["arch='durations'", "preset='tiny'", f"loss.align_anchor={anchor}"])
        task = TTSTask(cfg, ds)
        out = task.arch.teacher_forward(task, task.modules["tacotron"].eval(), b)
        spans[anchor] = out["alignment"][0, :, n].nonzero().flatten().tolist()
    assert spans[20.0] == list(range(start, start + frames[n] + 2))
    assert spans[0.0] != spans[20.0]
