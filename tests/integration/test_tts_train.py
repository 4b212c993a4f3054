import json
import sys
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
import torch

sys.path.insert(0, str(Path(__file__).parent))
from tts_synthetic import MANY, TEXTS, write_synthetic  # noqa: E402

from text2behaviour.core.artifacts import read_artifact_metadata  # noqa: E402
from text2behaviour.core.checkpoints import latest_checkpoint, load_checkpoint  # noqa: E402
from text2behaviour.core.errors import ConfigError, InputError  # noqa: E402
from text2behaviour.tts.data import TTSDataset, prepare  # noqa: E402
from text2behaviour.tts.inference import TTS  # noqa: E402
from text2behaviour.tts.losses import alignment_log_prior, alignment_metrics  # noqa: E402
from text2behaviour.tts.model import Tacotron, TacotronConfig  # noqa: E402
from text2behaviour.tts.text.symbols import default_symbols  # noqa: E402
from text2behaviour.tts.train import export_checkpoint, train  # noqa: E402

TINY = ["preset='tiny'", "train.batch_size=4", "train.lr=6e-3", "train.log_every=10", "data.eval_items=2",
        "data.griffin_lim_iters=0", "loss.guided_halflife=0"]


def test_tiny_model_overfits_four_utterances_with_monotonic_alignment(tmp_path):
    write_synthetic(tmp_path / "data")
    steps = 150
    res = train(None, tmp_path / "data", tmp_path / "run",
                TINY + [f"train.max_steps={steps}", f"train.eval_every={steps}", f"train.ckpt_every={steps}"],
                progress=False)
    assert res.status == "finished" and res.step == steps
    lines = [json.loads(x) for x in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    losses = [x["mel_post"] for x in lines if "mel_post" in x]
    assert losses[-1] < 0.6 * losses[0]
    # teacher-forced alignments of all four utterances, measured
    state = load_checkpoint(res.checkpoint)
    meta = json.loads(state["meta"])
    model = Tacotron(TacotronConfig(**{**meta["config"], "prenet": meta["config"]["prenet"]})).eval()
    model.load_state_dict(state["modules"]["tacotron"])
    ds = TTSDataset(tmp_path / "data")
    b = ds.collate(list(range(4)), model.cfg.r)
    with torch.no_grad():
        out = model(b["ids"], b["token_lens"], b["mels"])
    # Initial weights come from train.seed, so this is the same in every process and test order
    # on one machine (measured: 0.93, 0.87, 0.96, 0.92 on an Intel Xeon; 0.70, 0.78, 0.83, 0.92 on
    # an AMD EPYC, whose float32 sums take another order over 150 steps). Before, the weights
    # depended on what had run earlier in the process, and coverage ranged from 0.3 to 1.0.
    cov = []
    for k in range(4):
        steps_k = -(-int(b["mel_lens"][k]) // model.cfg.r)
        m = alignment_metrics(out["alignment"][k].numpy(), int(b["token_lens"][k]), steps_k)
        assert m["monotonic"] >= 0.95, m
        assert m["end"] >= 0.9, m
        assert m["coverage"] >= 0.65, m  # an untrained alignment covers ~0.1-0.3
        cov.append(m["coverage"])
    assert np.mean(cov) >= 0.8, cov
    assert (tmp_path / "run" / "eval" / f"step-{steps:08d}").is_dir()
    assert list((tmp_path / "run" / "eval" / f"step-{steps:08d}").glob("*-teacher.png"))
    # export -> load -> synthesise a training sentence
    art = export_checkpoint(state, tmp_path / "tts.safetensors")
    meta = read_artifact_metadata(art, "tts")
    assert {"config", "symbols", "melspec", "stats", "frontend", "name"} <= set(meta)
    tts = TTS.from_artifact(art)
    o = tts.synthesize(TEXTS[1])
    assert o.mel.shape[0] == 80 and np.isfinite(o.mel).all()
    assert o.alignment.shape == (o.mel.shape[1], len(o.tokens))


def _corpus(root: Path) -> Path:
    (root / "wavs").mkdir(parents=True)
    sr = 22050
    lines = []
    for k, text in enumerate(["So [breath] uh, I think that's, um, right.", "Dr. Smith paid $5.", "😀", "Hi there."]):
        t = np.arange(int(sr * (0.5 + 0.2 * k))) / sr
        tone = (0.3 * np.sin(2 * np.pi * (200 + 50 * k) * t)).astype(np.float32)
        sf.write(root / "wavs" / f"LJ{k:03d}.wav", tone, sr)
        lines.append(f"LJ{k:03d}|{text}|{text}")
    lines.append("LJ999|missing audio")
    (root / "metadata.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    return root


def test_prepare_writes_manifest_mels_stats(tmp_path):
    corpus = _corpus(tmp_path / "corpus")
    stats = prepare(corpus, tmp_path / "prep")
    man = [json.loads(x) for x in (tmp_path / "prep" / "manifest.jsonl").read_text().splitlines()]
    assert [m["id"] for m in man] == ["LJ000", "LJ001", "LJ003"]
    assert stats["skipped"] == 2  # emoji-only text, missing wav
    first = man[0]
    assert "[breath]" in first["tokens"] and "[uh]" in first["tokens"] and "[um]" in first["tokens"]
    mel = np.load(tmp_path / "prep" / first["mel"])
    assert mel.shape == (80, first["frames"]) and mel.dtype == np.float32
    assert len(stats["mel_mean"]) == 80 and all(s > 0 for s in stats["mel_std"])
    # each mel frame's F0 (the tones are 200, 250 and 350 Hz), NaN where unvoiced
    for m, hz in zip(man, (200, 250, 350), strict=True):
        lf0 = np.load(tmp_path / "prep" / m["pitch"])
        assert lf0.shape == (m["frames"],) and np.isfinite(lf0).mean() > 0.8
        assert abs(np.exp(np.nanmedian(lf0)) / hz - 1) < 0.02
    assert np.log(200) < stats["pitch"]["log_f0_mean"] < np.log(350) and stats["pitch"]["log_f0_std"] > 0.05
    assert "pitch" not in prepare(corpus, tmp_path / "nopitch", pitch=False)
    assert json.loads((tmp_path / "prep" / "symbols.json").read_text())[0] == "_"
    with pytest.raises(InputError, match="metadata.csv"):
        prepare(tmp_path / "nothing", tmp_path / "p2")


def test_prepare_resumes_and_parallel_matches_serial(tmp_path):
    corpus = _corpus(tmp_path / "corpus")
    serial = prepare(corpus, tmp_path / "a")
    logs: list[str] = []
    mel = tmp_path / "a" / "mels" / "LJ001.npy"
    mel.unlink()  # as if interrupted before this utterance
    np.save(tmp_path / "a" / "mels" / "LJ003.npy", np.zeros((3, 2), np.float32))  # a corrupt cache entry is redone
    again = prepare(corpus, tmp_path / "a", log=logs.append)
    assert any("resuming: 1 of 3" in m for m in logs)
    assert mel.is_file() and np.load(tmp_path / "a" / "mels" / "LJ003.npy").shape[0] == 80
    parallel = prepare(corpus, tmp_path / "b", jobs=2)
    for other in (again, parallel):
        assert other["frames"] == serial["frames"]
        np.testing.assert_allclose(other["mel_mean"], serial["mel_mean"], atol=1e-6)
    assert (tmp_path / "a" / "manifest.jsonl").read_text() == (tmp_path / "b" / "manifest.jsonl").read_text()
    # a folder prepared without pitch gains it on a rerun, its mels reused as they are
    prepare(corpus, tmp_path / "c", pitch=False)
    mel_c = tmp_path / "c" / "mels" / "LJ001.npy"
    before = mel_c.stat().st_mtime_ns
    added = prepare(corpus, tmp_path / "c")
    assert mel_c.stat().st_mtime_ns == before and added["pitch"] == serial["pitch"]
    assert (tmp_path / "c" / "manifest.jsonl").read_text() == (tmp_path / "a" / "manifest.jsonl").read_text()


def test_cli_prepare_train_resume_export(tmp_path):
    from typer.testing import CliRunner

    from text2behaviour.cli import app

    runner = CliRunner()
    corpus = _corpus(tmp_path / "corpus")
    r = runner.invoke(app, ["prepare", "tts", str(corpus), "-o", str(tmp_path / "prep")])
    assert r.exit_code == 0, r.output
    cfg = tmp_path / "c.toml"
    cfg.write_text('preset = "tiny"\n[train]\nbatch_size = 2\nlog_every = 1\neval_every = 3\nckpt_every = 2\n'
                   '[data]\ngriffin_lim_iters = 4\neval_items = 1\n')
    base = ["train", "tts", "--config", str(cfg), "--data", str(tmp_path / "prep"), "--run", str(tmp_path / "run")]
    r = runner.invoke(app, base + ["--set", "train.max_steps=3"])
    assert r.exit_code == 0, r.output
    ev = tmp_path / "run" / "eval" / "step-00000003"
    assert list(ev.glob("*.wav")) and list(ev.glob("*-free.png")) and list(ev.glob("*.npy"))
    r = runner.invoke(app, base + ["--set", "train.max_steps=4"])  # resumes from step 3
    assert r.exit_code == 0 and "step 4" in r.output, r.output
    assert load_checkpoint(latest_checkpoint(tmp_path / "run"))["step"] == 4
    r = runner.invoke(app, ["export", str(tmp_path / "run"), "-o", str(tmp_path / "m.safetensors")])
    assert r.exit_code == 0, r.output
    tts = TTS.from_artifact(tmp_path / "m.safetensors")
    out = tts.synthesize("So [breath] um, hi.")
    assert out.mel.shape[1] > 0 and tts.meta["kind"] == "tts"
    r = runner.invoke(app, base + ["--set", "model.n_symbols=3"])
    assert r.exit_code == 2 and "n_symbols" in r.output


def test_unknown_config_key_is_rejected(tmp_path):
    write_synthetic(tmp_path / "data")
    with pytest.raises(ConfigError, match="did you mean"):
        train(None, tmp_path / "data", tmp_path / "run", ["model.enc_lstmm=3"], progress=False)
    with pytest.raises(ConfigError, match="arch: unknown 'transformer'"):
        train(None, tmp_path / "data", tmp_path / "run", ["arch='transformer'"], progress=False)
    with pytest.raises(ConfigError, match="dec_dilations"):  # a durations-model key, checked for that model
        train(None, tmp_path / "data", tmp_path / "run", ["arch='durations'", "model.dec_dilations=[]"], progress=False)
    with pytest.raises(ConfigError, match="model.r"):  # an attention-model key is unknown to the durations model
        train(None, tmp_path / "data", tmp_path / "run", ["arch='durations'", "model.r=2"], progress=False)


def test_tiny_durations_model_learns_the_true_durations(tmp_path):
    """Synthetic data holds every symbol for a known 2 + id % 3 frames: the jointly trained
    aligner must find those boundaries, the duration predictor must learn them, and the
    exported model must speak each token for about its true duration. (Twelve sentences, not
    four: with four, a labelling shifted by whole tokens explains the data as well.)"""
    write_synthetic(tmp_path / "data", MANY)
    steps = 300
    res = train(None, tmp_path / "data", tmp_path / "run",
                ["arch='durations'", "preset='tiny'", "train.batch_size=6", "train.lr=5e-3", "train.log_every=10",
                 "data.eval_items=1", "data.griffin_lim_iters=0", "loss.align_bin_start=100",
                 f"train.max_steps={steps}", f"train.eval_every={steps}", f"train.ckpt_every={steps}"], progress=False)
    assert res.status == "finished" and res.step == steps
    lines = [json.loads(x) for x in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    losses = [x["mel_post"] for x in lines if "mel_post" in x]
    assert losses[-1] < 0.5 * losses[0]
    state = load_checkpoint(res.checkpoint)
    art = export_checkpoint(state, tmp_path / "tts.safetensors")
    tts = TTS.from_artifact(art, engine="torch")  # the teacher-forced pass below is the torch module's
    assert tts.has_durations
    ds = TTSDataset(tmp_path / "data")
    idx = list(range(len(ds)))
    b = ds.collate(idx, 1)
    table = default_symbols()
    true = [[2 + table.id(ds.symbols.to_list()[i]) % 3 for i in ids[:-1]] + [2] for ids in ds.ids]
    assert [sum(t) for t in true] == [it["frames"] for it in ds.items]
    prior = alignment_log_prior(b["token_pos"], b["mel_lens"], b["mels"].shape[2], 0.1)
    with torch.no_grad():
        out = tts.model(b["ids"], b["token_lens"], b["mels"], b["mel_lens"], log_prior=prior)
    # boundary error in frames: an untrained aligner (the prior alone) is off by ~3 on average.
    # The query convolution sees +-1 frame, so a uniform 1-frame shift is as good to the
    # forward-sum loss (measured: mean 0.87-0.88, 94 % within one frame; 11.6 ms at 86 fps).
    err = np.concatenate([np.abs(np.cumsum(out["durations"][k, : len(t)].numpy()) - np.cumsum(t))
                          for k, t in enumerate(true)])
    assert err.mean() <= 1.0 and np.mean(err <= 1) >= 0.9, (err.mean(), np.bincount(err.astype(int)))
    pred = tts.decode([ds.ids[k] for k in idx])
    err = np.concatenate([np.abs(p.alignment.sum(0) - np.array(t)) for p, t in zip(pred, true, strict=True)])
    assert err.mean() <= 0.6, err.mean()
    o = tts.synthesize(TEXTS[1])
    assert o.finished and np.isfinite(o.mel).all() and o.alignment.shape == (o.mel.shape[1], len(o.tokens))


def test_initial_weights_come_from_the_config_seed(tmp_path):
    write_synthetic(tmp_path / "data")
    states = []
    for k, rng in enumerate((1, 2)):
        torch.manual_seed(rng)  # whatever ran before in the process must not matter
        res = train(None, tmp_path / "data", tmp_path / f"run{k}",
                    TINY + ["train.max_steps=1", "train.eval_every=100", "train.ckpt_every=1"], progress=False)
        states.append(load_checkpoint(res.checkpoint)["modules"]["tacotron"])
    assert all(torch.equal(states[0][n], states[1][n]) for n in states[0])
    other = train(None, tmp_path / "data", tmp_path / "run-seed", TINY + ["train.max_steps=1", "train.eval_every=100",
                  "train.ckpt_every=1", "train.seed=7"], progress=False)
    w = load_checkpoint(other.checkpoint)["modules"]["tacotron"]
    assert not torch.equal(w["encoder.embed.weight"], states[0]["encoder.embed.weight"])


def test_mel_patch_discriminator_trains_beside_the_durations_model_and_is_not_exported(tmp_path):
    """loss.adv_weight > 0: from adv_start the discriminator takes its own optimiser step each
    step and the TTS gets the adversarial and feature-matching terms; the checkpoint holds the
    discriminator (resume), the exported artifact only the TTS."""
    write_synthetic(tmp_path / "data", MANY)
    args = ["arch='durations'", "preset='tiny'", "train.batch_size=4", "train.log_every=1", "data.eval_items=1",
            "data.griffin_lim_iters=0", "loss.adv_weight=0.5", "loss.adv_start=3", "loss.adv_frames=16",
            "train.eval_every=100", "train.ckpt_every=4"]
    res = train(None, tmp_path / "data", tmp_path / "run", args + ["train.max_steps=8"], progress=False)
    assert res.status == "finished" and res.step == 8
    lines = [json.loads(x) for x in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    lines = [x for x in lines if "mel_post" in x]
    assert [("disc" in x) for x in lines] == [False] * 3 + [True] * 5
    assert all(np.isfinite([x["disc"], x["adv"], x["fm"]]).all() and x["disc"] > 0 for x in lines[3:])
    # the logged loss includes the terms: it exceeds the regression losses' sum by at least the adversarial one
    x = lines[-1]
    assert x["loss"] >= x["mel_pre"] + x["mel_post"] + 0.5 * x["adv"] - 1e-4
    state = load_checkpoint(res.checkpoint)
    assert set(state["modules"]) == {"tacotron", "mel_disc"}
    d0 = {k: v.clone() for k, v in state["modules"]["mel_disc"].items()}
    res = train(None, tmp_path / "data", tmp_path / "run", args + ["train.max_steps=10"], progress=False)
    assert res.step == 10
    d1 = load_checkpoint(res.checkpoint)["modules"]["mel_disc"]
    assert any(not torch.equal(d0[k], d1[k]) for k in d0)  # resumed and trained on
    art = export_checkpoint(load_checkpoint(res.checkpoint), tmp_path / "tts.safetensors")
    from safetensors import safe_open

    with safe_open(str(art), "np") as f:
        assert not any("disc" in k for k in f.keys())
    assert TTS.from_artifact(art).synthesize(TEXTS[1]).mel.shape[0] == TTS.from_artifact(art).config.n_mels
    with pytest.raises(ConfigError, match="adv_weight needs arch 'durations'"):
        train(None, tmp_path / "data", tmp_path / "run-att", TINY + ["loss.adv_weight=0.1", "train.max_steps=1"],
              progress=False)


def test_mel_windows_pick_the_same_span_of_real_and_generated_within_each_length():
    from text2behaviour.tts.adversarial import mel_windows

    torch.manual_seed(0)
    real = torch.arange(2 * 3 * 40, dtype=torch.float32).view(2, 3, 40) + 1
    fake = -real
    lens = torch.tensor([40, 10])
    for _ in range(20):
        r, f = mel_windows(real, fake, lens, 16)
        assert r.shape == f.shape == (2, 3, 16) and torch.equal(r, -f)
        assert (r[1, :, 10:] == 0).all() and (r[1, :, :10] != 0).all()  # the short item: its 10 frames, then zeros
        start = int(r[0, 0, 0] - 1)
        assert 0 <= start <= 24 and torch.equal(r[0], real[0, :, start:start + 16])


def test_prepare_with_more_mel_bands_trains_a_model_that_speaks_them(tmp_path):
    """`t2b prepare tts --n-mels 256`: the mels, the statistics, the durations model (with a
    narrower aligner query, model.align_channels) and its artifact all have 256 bands, and the
    Griffin-Lim vocoder the Synthesizer pairs with it follows its MelSpec."""
    from typer.testing import CliRunner

    from text2behaviour.cli import app

    runner = CliRunner()
    corpus = _corpus(tmp_path / "corpus")
    r = runner.invoke(app, ["prepare", "tts", str(corpus), "-o", str(tmp_path / "prep"), "--n-mels", "256"])
    assert r.exit_code == 0, r.output
    mel = np.load(next((tmp_path / "prep" / "mels").glob("*.npy")))
    stats = json.loads((tmp_path / "prep" / "stats.json").read_text())
    assert mel.shape[0] == 256 and len(stats["mel_mean"]) == 256 and stats["melspec"]["n_mels"] == 256
    res = train(None, tmp_path / "prep", tmp_path / "run",
                ["arch='durations'", "preset='tiny'", "model.align_channels=24", "train.batch_size=2",
                 "train.max_steps=2", "train.eval_every=100", "train.ckpt_every=2", "data.griffin_lim_iters=0"],
                progress=False)
    state = load_checkpoint(res.checkpoint)
    assert state["modules"]["tacotron"]["aligner.query.0.weight"].shape == (48, 256, 3)
    art = export_checkpoint(state, tmp_path / "m.safetensors")
    from text2behaviour.vocoder.load import load_vocoder

    tts = TTS.from_artifact(art)
    out = tts.synthesize("Hi there.")
    assert out.mel.shape[0] == 256 and tts.melspec.n_mels == 256
    wav = load_vocoder("griffinlim", melspec=tts.melspec).vocode_numpy(out.mel)
    assert np.isfinite(wav).all() and len(wav) == out.mel.shape[1] * tts.melspec.hop_length
    r = runner.invoke(app, ["prepare", "tts", str(corpus), "-o", str(tmp_path / "p2"), "--n-mels", "0"])
    assert r.exit_code == 2 and "n_mels" in r.output and "Traceback" not in r.output
