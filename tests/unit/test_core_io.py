import json

import numpy as np
import pytest
import soundfile as sf
import torch

from text2behaviour.core.artifacts import FORMAT_VERSION, load_artifact, save_artifact
from text2behaviour.core.audio import audio_info, read_audio, resample, write_wav
from text2behaviour.core.checkpoints import load_checkpoint, save_checkpoint
from text2behaviour.core.errors import ArtifactError, AudioError
from text2behaviour.core.io import atomic_path, write_json_atomic


# ------------------------------------------------------------------ audio
@pytest.mark.parametrize("fmt", ["wav", "flac", "ogg"])
def test_read_formats_mix_to_mono(tmp_path, fmt):
    sr = 16000
    t = np.arange(sr) / sr
    stereo = np.stack([np.sin(2 * np.pi * 440 * t), np.zeros_like(t)], axis=1) * 0.5
    p = tmp_path / f"x.{fmt}"
    sf.write(p, stereo, sr)
    wav, got_sr = read_audio(p)
    assert got_sr == sr and wav.dtype == np.float32 and wav.ndim == 1
    tol = 0.05 if fmt == "ogg" else 1e-3
    assert np.max(np.abs(wav - 0.25 * np.sin(2 * np.pi * 440 * t))) < tol


def test_resample_keeps_frequency():
    sr = 48000
    t = np.arange(sr) / sr
    y = resample(np.sin(2 * np.pi * 1000 * t).astype(np.float32), sr, 22050)
    assert abs(len(y) - 22050) <= 1
    spec = np.abs(np.fft.rfft(y))
    assert abs(np.argmax(spec) * 22050 / len(y) - 1000) < 2


def test_read_with_resample(tmp_path):
    p = tmp_path / "a.wav"
    sf.write(p, np.zeros(48000, np.float32) + 0.1, 48000)
    wav, sr = read_audio(p, sample_rate=22050)
    assert sr == 22050 and abs(len(wav) - 22050) <= 1


def test_bad_audio_files(tmp_path):
    (tmp_path / "empty.wav").write_bytes(b"")
    (tmp_path / "text.wav").write_text("hello, not audio")
    sf.write(tmp_path / "zero.wav", np.zeros((0,), np.float32), 16000)
    with pytest.raises(AudioError, match="missing.wav: file not found"):
        read_audio(tmp_path / "missing.wav")
    with pytest.raises(AudioError, match="empty.wav: file is empty"):
        read_audio(tmp_path / "empty.wav")
    with pytest.raises(AudioError, match="text.wav: not a readable audio file"):
        read_audio(tmp_path / "text.wav")
    with pytest.raises(AudioError, match="0 samples"):
        read_audio(tmp_path / "zero.wav")
    with pytest.raises(AudioError, match="is a folder"):
        read_audio(tmp_path)


def test_write_wav_atomic_and_round_trip(tmp_path):
    x = (0.5 * np.sin(np.linspace(0, 100, 8000))).astype(np.float32)
    p = write_wav(tmp_path / "o.wav", x, 8000)
    y, sr = read_audio(p)
    assert sr == 8000 and np.max(np.abs(x - y)) < 1e-4
    assert audio_info(p)["frames"] == 8000
    assert [q.name for q in tmp_path.iterdir()] == ["o.wav"]
    with pytest.raises(AudioError, match="NaN"):
        write_wav(tmp_path / "n.wav", np.array([np.nan], np.float32), 8000)
    assert not (tmp_path / "n.wav").exists()


def test_blocked_wav_writer_gives_libsndfile_s_bytes(tmp_path, monkeypatch):
    """write_wav converts 16-bit PCM block by block (no whole-signal copy); the file is byte for
    byte what soundfile writes, across block edges, clipping and values near one LSB."""
    import io

    import soundfile as sf

    from text2behaviour.core import audio

    monkeypatch.setattr(audio, "_BLOCK", 1000)
    rng = np.random.default_rng(0)
    lsb = 1 / 32768
    x = np.concatenate([rng.uniform(-1.3, 1.3, 3500), rng.uniform(-3 * lsb, 3 * lsb, 2000),
                        [1.0, -1.0, 0.5 * lsb, -0.5 * lsb, 1.5 * lsb, -1.5 * lsb]]).astype(np.float32)
    ref = io.BytesIO()
    sf.write(ref, np.clip(x, -1, 1), 22050, format="WAV", subtype="PCM_16")
    assert write_wav(tmp_path / "b.wav", x, 22050).read_bytes() == ref.getvalue()
    assert audio.wav_bytes(x, 22050) == ref.getvalue()
    with pytest.raises(AudioError, match="NaN"):  # a bad sample in a later block: nothing written
        write_wav(tmp_path / "late.wav", np.concatenate([x, [np.inf]]).astype(np.float32), 22050)
    assert sorted(q.name for q in tmp_path.iterdir()) == ["b.wav"]


def test_atomic_path_leaves_target_on_failure(tmp_path):
    target = tmp_path / "keep.json"
    write_json_atomic(target, {"a": 1})
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("partial")
            raise RuntimeError("crash mid-write")
    assert json.loads(target.read_text()) == {"a": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.json"]


def test_atomic_files_get_the_umask_mode(tmp_path):
    import os

    import torch

    from text2behaviour.core.artifacts import save_artifact

    old = os.umask(0o022)
    try:
        p = write_json_atomic(tmp_path / "m.json", {})
        art = save_artifact(tmp_path / "m.safetensors", {"w": torch.zeros(2)}, kind="tts", config={}, meta={})
    finally:
        os.umask(old)
    assert (p.stat().st_mode & 0o777) == 0o644
    assert (art.stat().st_mode & 0o777) == 0o644  # safetensors replaces the temporary file it is given


# ------------------------------------------------------------------ artifacts
def _save(path, **kw):
    t = {"w": torch.arange(6, dtype=torch.float32).reshape(2, 3), "b": torch.ones(3)}
    return save_artifact(path, t, kind=kw.pop("kind", "tts"), config={"hidden": 8}, symbols=["a", "b"], **kw)


def test_artifact_round_trip(tmp_path):
    p = _save(tmp_path / "m.safetensors")
    art = load_artifact(p, kind="tts")
    assert art.kind == "tts" and art.config == {"hidden": 8} and art.meta["symbols"] == ["a", "b"]
    assert art.meta["format_version"] == FORMAT_VERSION
    assert torch.equal(art.tensors["w"], torch.arange(6, dtype=torch.float32).reshape(2, 3))


def test_artifact_errors(tmp_path):
    p = _save(tmp_path / "m.safetensors")
    with pytest.raises(ArtifactError, match="expected a 'gesture' artifact, got a 'tts' artifact"):
        load_artifact(p, kind="gesture")
    trunc = tmp_path / "t.safetensors"
    trunc.write_bytes(p.read_bytes()[:-10])
    with pytest.raises(ArtifactError, match="truncated"):
        load_artifact(trunc)
    trunc.write_bytes(p.read_bytes()[:5])
    with pytest.raises(ArtifactError, match="truncated"):
        load_artifact(trunc)
    newer = tmp_path / "n.safetensors"
    from safetensors.torch import save_file

    meta = {"format_version": FORMAT_VERSION + 1, "kind": "tts", "config": {}, "package_version": "9"}
    save_file({"x": torch.zeros(1)}, str(newer), metadata={"t2b": json.dumps(meta)})
    with pytest.raises(ArtifactError, match="newer than this text2behaviour supports"):
        load_artifact(newer)
    foreign = tmp_path / "f.safetensors"
    save_file({"x": torch.zeros(1)}, str(foreign))
    with pytest.raises(ArtifactError, match="not a text2behaviour artifact"):
        load_artifact(foreign)
    with pytest.raises(ArtifactError, match="file not found"):
        load_artifact(tmp_path / "none.safetensors")


def test_checkpoint_round_trip_and_truncation(tmp_path):
    state = {"step": 3, "w": torch.randn(4), "nested": {"a": [1, 2]}}
    p = save_checkpoint(tmp_path / "ckpt-00000003.pt", state)
    back = load_checkpoint(p)
    assert back["step"] == 3 and torch.equal(back["w"], state["w"]) and back["nested"] == {"a": [1, 2]}
    bad = tmp_path / "bad.pt"
    bad.write_bytes(p.read_bytes()[: len(p.read_bytes()) // 2])
    with pytest.raises(ArtifactError, match="unreadable or truncated checkpoint"):
        load_checkpoint(bad)


def test_find_model_takes_the_last_name_in_the_first_folder_that_has_one(tmp_path, monkeypatch):
    from text2behaviour.core import model_lookup
    from text2behaviour.core.errors import ArtifactError

    extra, env, shipped = (tmp_path / n for n in ("extra", "env", "shipped"))
    for d, names in ((extra, []), (env, ["tts-a", "tts-b", "vocoder-z"]), (shipped, ["tts-c"])):
        d.mkdir()
        for n in names:
            (d / f"{n}.safetensors").write_bytes(b"")
    monkeypatch.setattr(model_lookup, "SHIPPED_MODELS", shipped)
    monkeypatch.setenv("T2B_MODELS", str(env))
    assert model_lookup.model_dirs(extra) == [extra, env, shipped]
    assert model_lookup.find_model("tts", extra) == env / "tts-b.safetensors"  # last by name, first folder
    monkeypatch.delenv("T2B_MODELS")
    assert model_lookup.find_model("tts", extra) == shipped / "tts-c.safetensors"
    with pytest.raises(ArtifactError, match="no gesture model installed"):
        model_lookup.find_model("gesture", extra)


def test_refuse_overwrite_sees_one_file_however_spelled(tmp_path):
    import os

    from text2behaviour.core.errors import InputError
    from text2behaviour.core.io import refuse_overwrite, same_file

    a = tmp_path / "a.wav"
    a.write_text("x")
    os.symlink("a.wav", tmp_path / "sym.wav")
    os.link(a, tmp_path / "hard.wav")
    os.symlink(".", tmp_path / "here")
    import re

    for spelling in ["nosuchdir/../a.wav", "x/y/../../a.wav", "./a.wav", "sym.wav", "hard.wav", "here/a.wav"]:
        out = f"{tmp_path}/{spelling}"
        assert same_file(out, a), spelling
        with pytest.raises(InputError, match="^" + re.escape(f"{out}: refusing to overwrite the input recording "
                                                             f"{a} (the same file)")):
            refuse_overwrite([tmp_path / "b.wav", out], {"text": None, "recording": a})
    assert not same_file(tmp_path / "b.wav", a) and not same_file(tmp_path / "a\0.wav", a)
    refuse_overwrite([tmp_path / "b.wav"], {"recording": a, "stdin": "-", "none": None})
    assert not (tmp_path / "nosuchdir").exists()
