"""Whole training runs under torchrun (2 gloo CPU processes) for the three trainers.

Why a 2-rank run equals one process with the same global batch (core/distributed.py):
train.batch_size is the global batch; both ranks draw it from the same (seed, step) generator
and each trains on its contiguous half; DDP averages the halves' gradients, which equals the
global mean's gradient because every loss here is a mean with equal normalisers per rank
(fixed-size windows and segments; equal-length TTS utterances); BatchNorm uses the global
batch's statistics (CPUSyncBatchNorm) and ActNorm pools its initial statistics; dropout is 0
(dropout masks come from a per-rank RNG and cannot equal one process's).

What still differs is float summation order (two half-batch gradients summed by gloo vs one
batch): losses and weights agree to TOL (below) over STEPS steps.

Run this group alone with `pytest -m distributed`.
"""

import json
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).parent))
sys.path.insert(0, str(Path(__file__).parent.parent / "unit"))
from test_vocoder_train import TINY as VOCODER_TINY  # noqa: E402
from test_vocoder_train import make_corpus  # noqa: E402
from tts_synthetic import TEXTS  # noqa: E402

from text2behaviour.core.checkpoints import latest_checkpoint, list_checkpoints, load_checkpoint  # noqa: E402
from text2behaviour.core.features import MelSpec  # noqa: E402
from text2behaviour.gesture import train as gesture_train  # noqa: E402
from text2behaviour.gesture.data import GestureDataConfig, prepare_gesture  # noqa: E402
from text2behaviour.gesture.synthetic import synthetic_corpus  # noqa: E402
from text2behaviour.tts import train as tts_train  # noqa: E402
from text2behaviour.tts.data import write_prepared  # noqa: E402
from text2behaviour.tts.text.frontend import FrontendConfig, analyze  # noqa: E402
from text2behaviour.tts.text.symbols import default_symbols  # noqa: E402
from text2behaviour.vocoder import train as vocoder_train  # noqa: E402

pytestmark = pytest.mark.distributed

# (per-step loss, relative; distance between the two runs' final weights relative to how far
# training moved them over the last 4 steps). Measured on CPU: gesture 2.6e-6 / 5.8e-4, vocoder
# 3.9e-7 / 2.4e-6, TTS 3.6e-4 / 0.04. TTS is looser because its BatchNorm-heavy tiny model
# amplifies float rounding: two SINGLE-process runs whose BatchNorm differs only in rounding
# (torch's kernel vs CPUSyncBatchNorm's sums) also differ by 3e-4 in loss after 5 steps. The
# first step's loss (the global batch's forward) agrees to 1e-6 for all three.
TOL = {"gesture": (2e-5, 2e-3), "tts": (2e-3, 0.2), "vocoder": (5e-6, 2e-5)}
STEPS = 8
T2B = Path(sys.executable).parent / "t2b"

COMMON = [f"train.max_steps={STEPS}", "train.log_every=1", "train.warmup_steps=0", "train.ckpt_every=4",
          "train.schedule='constant'",
          "train.num_threads=1"]
GESTURE = ["window=20", "model.n_steps=2", "model.hidden=24", "model.cond_embed=24", "model.control_past=2",
           "model.control_future=4", "model.prev_poses=2", "model.pose_dropout=0.0", "train.batch_size=8",
           "train.lr=3e-3", "train.eval_every=4", *COMMON]
TTS = ["preset='tiny'", "train.batch_size=4", "train.lr=1e-3", "train.eval_every=1000", "data.eval_items=1",
       "data.griffin_lim_iters=0", *COMMON]
VOCODER = [*VOCODER_TINY, "train.eval_every=1000", *COMMON]


# ------------------------------------------------------------------ fixtures
def _equal_length_tts(out: Path) -> Path:
    """Four utterances of 12 tokens x 3 frames: every rank's masked means share one normaliser."""
    table = default_symbols()
    rng = np.random.default_rng(0)
    shapes = rng.normal(-5.0, 2.0, size=(len(table), 80)).astype(np.float32)
    items = []
    for k, text in enumerate(TEXTS):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            utt = analyze(text)
        toks = list(utt.symbols[:12])
        cols = [shapes[table.id(s)] for s in toks for _ in range(3)] + [shapes[table.end_id]] * 3
        mel = np.stack(cols, 1) + rng.normal(0, 0.05, size=(80, len(cols))).astype(np.float32)
        items.append({"id": f"utt{k}", "text": text, "normalized": utt.normalized, "tokens": toks, "mel": mel})
    write_prepared(out, items, MelSpec(), FrontendConfig())
    return out


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    d = tmp_path_factory.mktemp("ddp-data")
    synthetic_corpus(d / "gcorpus", n_clips=2, seconds=4.0, fps=40.0)
    prepare_gesture(d / "gcorpus", d / "gesture", GestureDataConfig())
    make_corpus(d / "wavs", n=3, seconds=1.0)
    return {"gesture": d / "gesture", "tts": _equal_length_tts(d / "tts"), "vocoder": d / "wavs"}


TRAINERS = {"gesture": gesture_train, "tts": tts_train, "vocoder": vocoder_train}  # one entry shape


def _single(kind: str, data: Path, run: Path, overrides: list[str]):
    return TRAINERS[kind].train(None, data, run, overrides, progress=False)


def _cmd(kind: str, data: Path, run: Path, overrides: list[str], logs: Path) -> list[str]:
    sets = [a for o in overrides for a in ("--set", o)]
    return [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
            "--log-dir", str(logs), "--redirects", "3", "--", str(T2B), "train", kind, "--data", str(data),
            "--run", str(run), *sets]


def _env() -> dict:
    return {**os.environ, "OMP_NUM_THREADS": "1"}


def _rank_log(logs: Path, rank: int, stream: str) -> str:
    files = sorted(logs.glob(f"**/{rank}/{stream}.log"))
    return "".join(f.read_text(errors="replace") for f in files)


def torchrun(kind: str, data: Path, run: Path, overrides: list[str]) -> Path:
    logs = run.parent / f"{run.name}-logs"
    r = subprocess.run(_cmd(kind, data, run, overrides, logs), capture_output=True, text=True, timeout=300,
                       env=_env())
    assert r.returncode == 0, (r.stderr[-2000:] + _rank_log(logs, 0, "stderr")[-2000:]
                               + _rank_log(logs, 1, "stderr")[-2000:])
    return logs


@pytest.fixture(scope="module")
def runs(data, tmp_path_factory):
    """Per trainer: the single-process run and the 2-rank run of the same config."""
    root = tmp_path_factory.mktemp("ddp-runs")
    done: dict[str, dict] = {}

    def get(kind: str) -> dict:
        if kind not in done:
            overrides = {"gesture": GESTURE, "tts": TTS, "vocoder": VOCODER}[kind]
            _single(kind, data[kind], root / f"{kind}-single", overrides)
            logs = torchrun(kind, data[kind], root / f"{kind}-ddp", overrides)
            done[kind] = {"single": root / f"{kind}-single", "ddp": root / f"{kind}-ddp", "logs": logs}
        return done[kind]

    return get


def _records(run: Path) -> list[dict]:
    return [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]


def _losses(run: Path) -> list[dict]:
    keep = ("loss", "mel_l1", "adv", "fm", "d_loss", "gate", "mel")
    return [{k: v for k, v in r.items() if k in keep} for r in _records(run) if "loss" in r]


def _weights(run: Path, ckpt: Path | None = None) -> dict[str, torch.Tensor]:
    st = load_checkpoint(ckpt or latest_checkpoint(run))
    return {f"{m}.{k}": v.double() for m, sd in st["modules"].items() for k, v in sd.items() if v.is_floating_point()}


# ------------------------------------------------------------------ tests
@pytest.mark.parametrize("kind", ["gesture", "tts", "vocoder"])
def test_two_ranks_match_one_process_with_the_same_global_batch(runs, kind):
    single, ddp = runs(kind)["single"], runs(kind)["ddp"]
    rtol, wtol = TOL[kind]
    ls, ld = _losses(single), _losses(ddp)
    assert len(ls) == len(ld) == STEPS and ls[0].keys() == ld[0].keys()
    assert ld[0]["loss"] == pytest.approx(ls[0]["loss"], rel=1e-6)
    for a, b in zip(ls, ld, strict=True):
        for k in a:
            assert b[k] == pytest.approx(a[k], rel=rtol, abs=1e-7), (kind, k, a, b)
    ws, wd = _weights(single), _weights(ddp)
    assert ws.keys() == wd.keys()
    # the two runs' weights, measured against how far training moved them over steps 5..8
    mid = _weights(single, list_checkpoints(single)[0][1])
    diff = sum(float((ws[k] - wd[k]).pow(2).sum()) for k in ws) ** 0.5
    moved = sum(float((ws[k] - mid[k]).pow(2).sum()) for k in ws) ** 0.5
    print(kind, "loss", max(abs(b[k] - a[k]) / abs(a[k]) for a, b in zip(ls, ld, strict=True) for k in a),
          "weights", diff / moved, moved)
    assert diff < wtol * moved, (kind, diff, moved)


@pytest.mark.parametrize("kind", ["gesture", "tts", "vocoder"])
def test_only_rank_zero_writes_checkpoints_and_logs(runs, kind):
    ddp, logs = runs(kind)["ddp"], runs(kind)["logs"]
    steps = [r["step"] for r in _records(ddp) if "loss" in r]
    assert steps == list(range(1, STEPS + 1))  # one line per step: rank 1 logged nothing
    assert [p.name for _, p in list_checkpoints(ddp)] == ["ckpt-00000004.pt", "ckpt-00000008.pt"]
    names = {p.name for p in ddp.iterdir()} - {"audio-cache"}
    assert names == {"config.toml", "metrics.jsonl", "ckpt-00000004.pt", "ckpt-00000008.pt"} | (
        {"eval"} if kind == "gesture" else set())
    if kind == "gesture":  # rank 0 evaluated (with the unwrapped model) while rank 1 waited
        assert (ddp / "eval" / "step-00000004" / "sample.bvh").is_file()
    assert f"step {STEPS}/{STEPS}" in _rank_log(logs, 0, "stderr")
    assert "step " not in _rank_log(logs, 1, "stderr")
    assert f"finished at step {STEPS}" in _rank_log(logs, 0, "stdout")  # the command's result line
    assert _rank_log(logs, 1, "stdout").strip() == ""


def _children(pid: int) -> list[int]:
    p = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(x) for x in p.read_text().split()] if p.exists() else []


def _worker_pid(torchrun_pid: int, rank: int) -> int | None:
    for pid in _children(torchrun_pid):
        try:
            env = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if f"RANK={rank}".encode() in env:
            return pid
    return None


def test_interrupted_run_resumes_exactly(data, runs, tmp_path):
    """SIGTERM to rank 0 only: both ranks stop at the same step, rank 0 saves; a second torchrun
    resumes; losses and weights equal the uninterrupted 2-rank run's bit for bit."""
    run = tmp_path / "run"
    long = [*GESTURE, "train.max_steps=100000", "train.ckpt_every=100000"]  # constant LR: max_steps is inert
    proc = subprocess.Popen(_cmd("gesture", data["gesture"], run, long, tmp_path / "logs"), env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            m = run / "metrics.jsonl"
            if m.exists() and len(m.read_text().splitlines()) >= 2:
                break
            time.sleep(0.05)
        pid = _worker_pid(proc.pid, 0)
        assert pid is not None and proc.poll() is None, "torchrun ended before it could be interrupted"
        os.kill(pid, signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err[-2000:]
    stopped = load_checkpoint(latest_checkpoint(run))["step"]
    assert 2 <= stopped < STEPS, stopped
    torchrun("gesture", data["gesture"], run, GESTURE)
    assert _losses(run) == _losses(runs("gesture")["ddp"])
    a, b = _weights(run), _weights(runs("gesture")["ddp"])
    assert all(torch.equal(a[k], b[k]) for k in a)


def _batchnorm_worker(rank, init_file, out_dir):
    import torch.distributed as dist

    from text2behaviour.core.distributed import sync_batchnorm

    torch.set_num_threads(1)
    dist.init_process_group("gloo", init_method=f"file://{init_file}", rank=rank, world_size=2)
    torch.manual_seed(0)
    net = sync_batchnorm(torch.nn.Sequential(torch.nn.Conv1d(3, 4, 3), torch.nn.BatchNorm1d(4)))
    x = (torch.randn(4, 3, 10, generator=torch.Generator().manual_seed(1)) * 3 + 2)[2 * rank : 2 * rank + 2]
    x.requires_grad_(True)
    y = net(x)
    (y * torch.arange(y.numel()).reshape(y.shape)).sum().backward()
    bn = net[1]
    torch.save({"y": y.detach(), "gx": x.grad, "gw": net[0].weight.grad, "rm": bn.running_mean, "rv": bn.running_var},
               os.path.join(out_dir, f"bn{rank}.pt"))
    dist.destroy_process_group()


def test_cpu_sync_batchnorm_equals_batchnorm_of_the_global_batch(tmp_path):
    import torch.multiprocessing as mp

    mp.spawn(_batchnorm_worker, args=(str(tmp_path / "init"), str(tmp_path)), nprocs=2, join=True)
    r = [torch.load(tmp_path / f"bn{k}.pt") for k in (0, 1)]
    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Conv1d(3, 4, 3), torch.nn.BatchNorm1d(4))
    x = (torch.randn(4, 3, 10, generator=torch.Generator().manual_seed(1)) * 3 + 2).requires_grad_(True)
    y = net(x)
    w = torch.arange(y.numel() // 2).reshape(2, *y.shape[1:])
    (y * torch.cat([w, w])).sum().backward()  # each rank weighs its own outputs the same way
    assert torch.allclose(torch.cat([r[0]["y"], r[1]["y"]]), y.detach(), atol=1e-5)
    assert torch.allclose(torch.cat([r[0]["gx"], r[1]["gx"]]), x.grad, atol=1e-4)
    assert torch.allclose(r[0]["gw"] + r[1]["gw"], net[0].weight.grad, rtol=1e-5, atol=1e-4)
    for k in (0, 1):
        assert torch.allclose(r[k]["rm"], net[1].running_mean, atol=1e-6)
        assert torch.allclose(r[k]["rv"], net[1].running_var, atol=1e-5)


def _task(kind: str, data: Path, run: Path, overrides: list[str]):
    from text2behaviour.core.train import Trainer
    from text2behaviour.gesture.train import GestureTask
    from text2behaviour.tts.data import TTSDataset
    from text2behaviour.tts.train import TTSTask
    from text2behaviour.vocoder.train import VocoderTask

    cfg = TRAINERS[kind].load_train_config(None, overrides)
    if kind == "gesture":
        task = GestureTask(data, cfg)
    elif kind == "tts":
        task = TTSTask(cfg, TTSDataset(data, cfg.data.max_frames, cfg.data.max_tokens))
    else:
        task = VocoderTask(cfg, data, run)
    return task, Trainer(task, cfg.train, run, progress=False)


def _rows(kind: str, b) -> list:
    """One hashable identity per batch row."""
    if kind == "tts":
        return list(b["idx"])
    x = b["x"] if kind == "gesture" else b[1]
    return [tuple(r.flatten()[:64].tolist()) for r in x]


@pytest.mark.parametrize("kind", ["gesture", "tts", "vocoder"])
def test_rank_shares_differ_and_together_are_the_global_batch(data, tmp_path, kind):
    """What each of 2 ranks loads at a step (the trainer's rank set by hand, in one process):
    different halves whose concatenation is exactly the one-process batch; over 12 steps the
    shares reach every clip / utterance / file of the corpus."""
    from text2behaviour.core.train import step_seed

    overrides = {"gesture": GESTURE, "tts": [*TTS, "train.batch_size=2"], "vocoder": VOCODER}[kind]
    task, tr = _task(kind, data[kind], tmp_path, overrides)
    seen = set()
    for step in range(1, 13):
        def draw(rank, world, step=step):
            tr.rank, tr.world_size = rank, world
            return task.batch(step, torch.Generator().manual_seed(step_seed(tr.cfg.seed, step)))

        whole, r0, r1 = draw(0, 1), draw(0, 2), draw(1, 2)
        assert _rows(kind, r0) + _rows(kind, r1) == _rows(kind, whole)
        assert len(_rows(kind, r0)) == len(_rows(kind, whole)) // 2
        assert _rows(kind, r0) != _rows(kind, r1)  # (sampling is with replacement: a window may recur)
        if kind == "gesture":
            for k in whole:
                assert torch.equal(torch.cat([r0[k], r1[k]]), whole[k])
        if kind == "vocoder":
            assert torch.equal(torch.cat([r0[0], r1[0]]), whole[0])
        if kind == "tts":
            seen |= set(r0["idx"]) | set(r1["idx"])
    if kind == "tts":
        assert seen == set(range(len(task.data)))
    else:  # the files / clips drawn in these steps, straight from the sampler
        tr.rank, tr.world_size = 0, 1
        n = len(task.recs) if kind == "gesture" else len(task.data.items)
        drawn = set()
        for step in range(1, 13):
            g = torch.Generator().manual_seed(step_seed(tr.cfg.seed, step))
            if kind == "gesture":
                drawn |= set(torch.multinomial(task.weights, tr.cfg.batch_size, True, generator=g).tolist())
            else:
                drawn |= {i for i, _ in task.data.draw(tr.cfg.batch_size, g)}
        assert drawn == set(range(n))


def test_global_batch_must_split_evenly(data, tmp_path, monkeypatch):
    from text2behaviour.core.errors import ConfigError

    monkeypatch.setenv("WORLD_SIZE", "2")
    with pytest.raises(ConfigError, match="multiple of the 2 ranks"):
        _task("gesture", data["gesture"], tmp_path, [*GESTURE, "train.batch_size=7"])
