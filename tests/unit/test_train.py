import json
import os
import signal

import pytest
import torch

from text2behaviour.core.checkpoints import list_checkpoints, load_checkpoint
from text2behaviour.core.errors import ArtifactError
from text2behaviour.core.train import TrainConfig, Trainer, TrainTask, lr_lambda


class TinyTask(TrainTask):
    kind = "tiny"

    def __init__(self, stop_at=None):
        super().__init__()
        torch.manual_seed(0)
        self.modules["net"] = torch.nn.Sequential(
            torch.nn.Linear(4, 16), torch.nn.Dropout(0.3), torch.nn.Tanh(), torch.nn.Linear(16, 1)
        )
        self.w = torch.tensor([[1.0], [-2.0], [0.5], [3.0]])
        self.stop_at = stop_at

    def batch(self, step, generator):
        x = torch.randn(8, 4, generator=generator)
        return x, x @ self.w

    def training_step(self, batch, step):
        if self.stop_at is not None and step == self.stop_at:
            self.trainer.stop_requested = True  # as a SIGTERM handler would
        x, y = batch
        return {"loss": torch.nn.functional.mse_loss(self.modules["net"](x), y)}


def _losses(run_dir):
    lines = (run_dir / "metrics.jsonl").read_text().splitlines()
    return [json.loads(x)["loss"] for x in lines if "loss" in json.loads(x)]


def _cfg(**kw):
    base = dict(max_steps=20, log_every=1, ckpt_every=5, eval_every=1000, lr=1e-2, schedule="noam", warmup_steps=5)
    base.update(kw)
    return TrainConfig(**base)


def test_resume_is_exact(tmp_path):
    a = Trainer(TinyTask(), _cfg(), tmp_path / "a", progress=False).fit()
    assert a.status == "finished" and a.step == 20
    r1 = Trainer(TinyTask(), _cfg(max_steps=10), tmp_path / "b", progress=False).fit()
    assert r1.step == 10
    r2 = Trainer(TinyTask(), _cfg(), tmp_path / "b", progress=False).fit()
    assert r2.step == 20
    la, lb = _losses(tmp_path / "a"), _losses(tmp_path / "b")
    assert len(la) == len(lb) == 20
    assert la == lb  # bit-exact, step for step
    assert la[-1] < la[0]
    again = Trainer(TinyTask(), _cfg(max_steps=15), tmp_path / "b", progress=False).fit()  # already past it
    assert again.status == "finished" and again.step == 20 and again.checkpoint == r2.checkpoint


def test_interrupt_saves_and_resumes_exactly(tmp_path):
    full = Trainer(TinyTask(), _cfg(), tmp_path / "a", progress=False).fit()
    res = Trainer(TinyTask(stop_at=7), _cfg(), tmp_path / "b", progress=False).fit()
    assert res.status == "interrupted" and res.step == 7
    assert res.checkpoint is not None and res.checkpoint.name == "ckpt-00000007.pt"
    Trainer(TinyTask(), _cfg(), tmp_path / "b", progress=False).fit()
    assert _losses(tmp_path / "a") == _losses(tmp_path / "b")
    assert full.step == 20


def test_sigterm_handler_requests_stop(tmp_path):
    t = Trainer(TinyTask(), _cfg(), tmp_path, progress=False)
    t._handle_signal(signal.SIGTERM, None)
    assert t.stop_requested
    with pytest.raises(KeyboardInterrupt):
        t._handle_signal(signal.SIGTERM, None)


def test_checkpoint_rotation_and_contents(tmp_path):
    Trainer(TinyTask(), _cfg(keep_last=2), tmp_path, progress=False).fit()
    steps = [s for s, _ in list_checkpoints(tmp_path)]
    assert steps == [15, 20]
    state = load_checkpoint(tmp_path / "ckpt-00000020.pt")
    assert {"modules", "optimizers", "schedulers", "rng", "step", "kind"} <= set(state)
    assert state["step"] == 20
    assert not list(tmp_path.glob("*.tmp"))
    # milestones survive the rotation
    Trainer(TinyTask(), _cfg(keep_last=1, keep_every=10), tmp_path / "m", progress=False).fit()
    assert [s for s, _ in list_checkpoints(tmp_path / "m")] == [10, 20]


def test_wrong_kind_checkpoint_is_refused(tmp_path):
    Trainer(TinyTask(), _cfg(max_steps=5), tmp_path, progress=False).fit()
    other = TinyTask()
    other.kind = "other"
    with pytest.raises(ArtifactError, match="'tiny' model"):
        Trainer(other, _cfg(), tmp_path, progress=False).fit()


@pytest.mark.parametrize("schedule", ["constant", "noam", "exponential", "cosine"])
def test_lr_schedules(schedule):
    cfg = TrainConfig(max_steps=100, schedule=schedule, warmup_steps=10, decay_every=10, decay_rate=0.5)
    f = lr_lambda(cfg)
    assert f(0) == pytest.approx(0.1)  # warm-up starts at 1/10
    assert f(9) == pytest.approx(1.0)
    if schedule == "constant":
        assert f(99) == pytest.approx(1.0)
    else:
        assert f(99) < 0.5


class DtypeTask(TinyTask):
    """TinyTask without dropout that records the dtype its network computes in."""

    def __init__(self):
        super().__init__()
        self.modules["net"][1].p = 0.0
        self.dtypes = set()

    def training_step(self, batch, step):
        x, y = batch
        out = self.modules["net"](x)
        self.dtypes.add(out.dtype)
        return {"loss": torch.nn.functional.mse_loss(out.float(), y)}


def _fit(tmp_path, name, **kw):
    task = DtypeTask()
    Trainer(task, _cfg(**kw), tmp_path / name, progress=False).fit()
    return task, _losses(tmp_path / name)


def test_bf16_autocast_is_off_on_cpu_unless_forced_and_close_to_fp32(tmp_path):
    t32, l32 = _fit(tmp_path, "fp32")
    tcpu, lcpu = _fit(tmp_path, "ignored", precision="bf16")  # CPU device: ignored without accel_on_cpu
    t16, l16 = _fit(tmp_path, "bf16", precision="bf16", accel_on_cpu=True)
    assert t32.dtypes == tcpu.dtypes == {torch.float32} and lcpu == l32
    assert t16.dtypes == {torch.bfloat16}
    # bf16 keeps 8 mantissa bits (relative rounding 2^-9 = 0.2 %): over 20 steps the losses stay
    # within 1 % of fp32 (measured: 0.15 %)
    assert l16 != l32 and all(abs(a - b) <= 0.01 * abs(a) for a, b in zip(l32, l16, strict=True))
    assert l16[-1] < 0.5 * l16[0]  # and it trains


def test_bad_precision_is_a_config_error():
    with pytest.raises(Exception, match="train.precision must be"):
        TrainConfig(precision="fp16")


def test_compile_is_off_on_cpu_unless_forced_and_matches_eager(tmp_path):
    from torch._dynamo.eval_frame import OptimizedModule

    plain = Trainer(DtypeTask(), _cfg(compile=True), tmp_path / "p", progress=False)
    assert not isinstance(plain.task.modules["net"], OptimizedModule)
    _, ref = _fit(tmp_path, "ref", max_steps=5)
    # the dynamo graph capture path with the "eager" backend (no C compiler, seconds, not minutes)
    task = DtypeTask()
    tr = Trainer(task, _cfg(max_steps=5, compile=True, compile_backend="eager", accel_on_cpu=True), tmp_path / "c",
                 progress=False)
    assert isinstance(tr.task.modules["net"], OptimizedModule)
    res = tr.fit()
    assert _losses(tmp_path / "c") == pytest.approx(ref, rel=1e-6)
    # checkpoints hold the plain module's weights (no "_orig_mod." prefix)
    assert set(load_checkpoint(res.checkpoint)["modules"]["net"]) == set(tr.raw_modules["net"].state_dict())


@pytest.mark.skipif(os.environ.get("T2B_TEST_INDUCTOR") != "1",
                    reason="inductor compiles this 2-layer net in ~180 s on the 2-core CI box (measured); "
                           "set T2B_TEST_INDUCTOR=1 to run")
def test_inductor_compile_trains_like_eager(tmp_path):
    _, ref = _fit(tmp_path, "ref", max_steps=5)
    _, got = _fit(tmp_path, "ind", max_steps=5, compile=True, accel_on_cpu=True)
    assert got == pytest.approx(ref, rel=1e-4)
