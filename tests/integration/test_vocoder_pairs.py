"""`t2b prepare vocoder-pairs`: teacher-forced TTS mels beside their recordings, for vocoder fine-tuning."""

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
import torch
from typer.testing import CliRunner

sys.path.insert(0, str(Path(__file__).parent))
from tts_synthetic import write_synthetic  # noqa: E402

from text2behaviour.cli import app  # noqa: E402
from text2behaviour.core.artifacts import save_artifact  # noqa: E402
from text2behaviour.core.errors import IncompatibleError, InputError  # noqa: E402
from text2behaviour.core.features import MelSpec  # noqa: E402
from text2behaviour.tts.data import TTSDataset  # noqa: E402
from text2behaviour.tts.inference import TTS  # noqa: E402
from text2behaviour.tts.losses import alignment_log_prior  # noqa: E402
from text2behaviour.tts.model import DurationTacotron, DurationTacotronConfig, Tacotron, TacotronConfig  # noqa: E402
from text2behaviour.tts.teacher_forced import write_vocoder_pairs  # noqa: E402
from text2behaviour.tts.text.symbols import default_symbols  # noqa: E402
from text2behaviour.vocoder.data import open_dataset  # noqa: E402


def _setup(tmp_path: Path, arch: str = "durations"):
    prep = tmp_path / "prep"
    stats = write_synthetic(prep)
    corpus = tmp_path / "corpus" / "wavs"
    corpus.mkdir(parents=True)
    ds = TTSDataset(prep)
    rng = np.random.default_rng(0)
    for it in ds.items:  # a recording of exactly the mel's frames
        sf.write(corpus / f"{it['id']}.wav", rng.uniform(-0.3, 0.3, it["frames"] * 256).astype(np.float32), 22050)
    syms = default_symbols()
    torch.manual_seed(0)
    if arch == "durations":
        cfg = DurationTacotronConfig.preset("tiny", n_symbols=len(syms))
        model = DurationTacotron(cfg)
    else:
        cfg = TacotronConfig.preset("tiny", n_symbols=len(syms))
        model = Tacotron(cfg)
    tts = TTS.from_model(model.eval(), cfg, syms, MelSpec(), stats=stats)
    return tts, ds, prep, corpus.parent


def _by_hand(tts, ds, i):
    """The teacher-forced mel of item i alone, computed directly from the model."""
    it = ds.items[i]
    real = np.load(ds.root / it["mel"]).astype(np.float32)
    ids = torch.tensor([tts.symbols.encode(it["tokens"])])
    r = tts.config.r
    t = -(-real.shape[1] // r) * r
    mel = torch.full((1, 80, t), float(np.log(tts.melspec.log_floor)))
    mel[0, :, : real.shape[1]] = torch.from_numpy(real)
    x = (mel - torch.from_numpy(tts._mean)) / torch.from_numpy(tts._std)
    lens, mlens = torch.tensor([ids.shape[1]]), torch.tensor([real.shape[1]])
    with torch.no_grad():
        if tts.arch.name == "durations":
            prior = alignment_log_prior(torch.from_numpy(ds.positions[i])[None], mlens, t, 0.1)
            out = tts.model(ids, lens, x, mlens, log_prior=prior)["mel_post"]
        else:
            out = tts.model(ids, lens, x)["mel_post"]
    return tts.denormalize(out)[0, :, : real.shape[1]].numpy(), real


@pytest.mark.parametrize("arch", ["durations", "attention"])
def test_pairs_are_the_teacher_forced_mels_frame_for_frame(tmp_path, arch):
    tts, ds, prep, corpus = _setup(tmp_path, arch)
    out = tmp_path / "pairs"
    s = write_vocoder_pairs(tts, prep, corpus, out, batch_size=3)  # batched, padded: must equal items alone
    assert s["written"] == len(ds) == 4 and s["skipped_existing"] == 0
    for i, it in enumerate(ds.items):
        got = np.load(out / f"{it['id']}.npy")
        want, real = _by_hand(tts, ds, i)
        assert got.shape == real.shape == (80, it["frames"])
        np.testing.assert_allclose(got, want, atol=1e-4)
        assert np.abs(got - real).mean() > 0.1  # the model's prediction, not a copy of the real mel
        assert (out / f"{it['id']}.wav").read_bytes() == (corpus / "wavs" / f"{it['id']}.wav").read_bytes()
    summary = json.loads((out / "pairs.json").read_text())
    assert summary["arch"] == arch and summary["pairs"] == 4 and summary["mel_l1"] > 0.1
    # the vocoder trainer reads the folder as pairs, the TTS mel as its input
    data, valid = open_dataset(out, MelSpec(), 512, "auto", None, 1)
    assert data.mode == "pairs" and len(data) + len(valid) == 4
    np.testing.assert_array_equal(valid[0].mel, np.load(out / f"{valid[0].name}.npy")[:, : valid[0].mel.shape[1]])
    # resume: everything already there is skipped and left as it was
    before = (out / f"{ds.items[0]['id']}.npy").stat().st_mtime_ns
    s2 = write_vocoder_pairs(tts, prep, corpus, out)
    assert s2["written"] == 0 and s2["skipped_existing"] == 4
    assert (out / f"{ds.items[0]['id']}.npy").stat().st_mtime_ns == before


def test_pairs_refuse_a_missing_recording_and_another_melspec(tmp_path):
    tts, ds, prep, corpus = _setup(tmp_path)
    uid = ds.items[2]["id"]
    (corpus / "wavs" / f"{uid}.wav").unlink()
    with pytest.raises(InputError, match=f"wavs/{uid}.wav"):
        write_vocoder_pairs(tts, prep, corpus, tmp_path / "out")
    assert not list((tmp_path / "out").glob("*.npy"))  # checked before any work
    other = TTS.from_model(tts.model, tts.config, tts.symbols, MelSpec(n_fft=2048, win_length=2048), stats=tts.stats)
    with pytest.raises(IncompatibleError, match="n_fft"):
        write_vocoder_pairs(other, prep, corpus, tmp_path / "out")


def test_cli_writes_pairs(tmp_path):
    tts, ds, prep, corpus = _setup(tmp_path)
    art = save_artifact(tmp_path / "tts.safetensors", dict(tts.model.state_dict()), kind="tts",
                        config=dataclasses.asdict(tts.config), symbols=tts.symbols.symbols,
                        melspec=MelSpec().to_dict(), stats=tts.stats, frontend={}, name="tiny")
    res = CliRunner().invoke(app, ["prepare", "vocoder-pairs", str(prep), "--corpus", str(corpus), "--model", str(art),
                                   "-o", str(tmp_path / "p"), "--limit", "2"])
    assert res.exit_code == 0, res.output
    assert "wrote 2 pairs" in res.output
    assert len(list((tmp_path / "p").glob("*.npy"))) == 2


def test_pairs_of_a_pitch_model_use_the_measured_pitch(tmp_path):
    """A TTS given the pitch (model.pitch) is teacher-forced with each frame's measured pitch, as
    in training; a prepared folder without pitch is a one-line error before any work."""
    from tts_synthetic import write_pitched

    prep = tmp_path / "prep"
    write_pitched(prep)
    ds = TTSDataset(prep)
    corpus = tmp_path / "corpus" / "wavs"
    corpus.mkdir(parents=True)
    for it in ds.items:
        sf.write(corpus / f"{it['id']}.wav", np.zeros(it["frames"] * 256, np.float32), 22050)
    syms = default_symbols()
    torch.manual_seed(0)
    cfg = dataclasses.replace(DurationTacotronConfig.preset("tiny", n_symbols=len(syms)), pitch=True)
    model = DurationTacotron(cfg).eval()
    torch.nn.init.normal_(model.pitch_embed.weight, std=1.0)  # zero at init: make the pitch matter
    tts = TTS.from_model(model, cfg, syms, MelSpec(), stats=ds.stats)
    out = tmp_path / "pairs"
    write_vocoder_pairs(tts, prep, corpus.parent, out, batch_size=3)
    for i, it in enumerate(ds.items):
        b = ds.collate([i], tts.config.r)
        prior = alignment_log_prior(b["token_pos"], b["mel_lens"], b["mels"].shape[2], 0.1)
        x = (b["mels"] * torch.from_numpy(ds.std) + torch.from_numpy(ds.mean) - torch.from_numpy(tts._mean)) \
            / torch.from_numpy(tts._std)
        with torch.no_grad():
            want = tts.model(b["ids"], b["token_lens"], x, b["mel_lens"], log_prior=prior, pitch=b["pitch"],
                             voiced=b["voiced"])["mel_post"]
            flat = tts.model(b["ids"], b["token_lens"], x, b["mel_lens"], log_prior=prior,
                             pitch=torch.zeros_like(b["pitch"]), voiced=b["voiced"])["mel_post"]
        want = tts.denormalize(want)[0, :, : it["frames"]].numpy()
        flat = tts.denormalize(flat)[0, :, : it["frames"]].numpy()
        got = np.load(out / f"{it['id']}.npy")
        np.testing.assert_allclose(got, want, atol=1e-4)
        assert np.abs(got - flat).mean() > 1e-2  # the pitch given changes the mel
    bare = tmp_path / "bare"
    write_synthetic(bare)
    with pytest.raises(InputError, match="given the pitch"):
        write_vocoder_pairs(tts, bare, corpus.parent, tmp_path / "out2")
