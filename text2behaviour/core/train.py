"""The one training loop every model uses.

A model plugs in as a `TrainTask`: it owns its modules, builds batches from a step number
and a seeded generator, and returns losses. The loop owns optimisers, LR schedules, gradient
clipping, checkpoints (every N steps and on SIGINT/SIGTERM), exact resume, evaluation hooks,
a JSONL metrics log and a progress line.

Exact resume: every step reseeds torch's global RNG and the batch generator from
(seed, step), so step s computes the same thing whether or not the run was interrupted
before it. Checkpoints also hold the RNG states for completeness.

Data parallel (torchrun/DDP): when WORLD_SIZE > 1 the loop joins the process group, wraps
each module in DistributedDataParallel (BatchNorm synchronised), gives every rank the same
batch generator so that a task draws the global batch (train.batch_size) and keeps its share
(`Trainer.shard`), agrees on stopping across ranks, logs losses averaged over ranks and writes
files only on rank 0; see core/distributed.py for why N ranks match one process.

Speed options (GPU): train.precision = "bf16" runs forward and loss under bf16 autocast;
train.compile = true wraps the modules in torch.compile. Both are off by default and ignored on
a CPU device unless train.accel_on_cpu = true.
"""

from __future__ import annotations

import json
import math
import os
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from text2behaviour.core import distributed
from text2behaviour.core.checkpoints import (
    checkpoint_path,
    latest_checkpoint,
    load_checkpoint,
    rotate_checkpoints,
    save_checkpoint,
)
from text2behaviour.core.errors import ArtifactError, ConfigError
from text2behaviour.core.io import ensure_dir, write_text_atomic

__all__ = ["TrainConfig", "TrainTask", "Trainer", "TrainResult", "fit_task", "lr_lambda", "step_seed"]


@dataclass
class TrainConfig:
    max_steps: int = 1000
    batch_size: int = 16
    optimizer: Literal["adam", "adamw"] = "adam"
    lr: float = 1e-3
    betas: tuple[float, float] = (0.9, 0.999)
    weight_decay: float = 0.0
    schedule: Literal["constant", "noam", "exponential", "cosine"] = "constant"
    warmup_steps: int = 0
    decay_rate: float = 0.5  # exponential: factor per decay_every steps
    decay_every: int = 10000
    min_lr_ratio: float = 0.01  # cosine floor
    grad_clip_norm: float | None = 1.0
    grad_clip_value: float | None = None
    log_every: int = 10
    eval_every: int = 500
    ckpt_every: int = 500
    keep_last: int = 3
    keep_every: int = 0  # also keep the checkpoints at multiples of this step (0: none), e.g. to compare them
    seed: int = 1234
    num_threads: int | None = None
    device: str = "cpu"
    precision: Literal["fp32", "bf16"] = "fp32"  # bf16: forward + loss under autocast
    compile: bool = False  # torch.compile the modules
    compile_backend: str = "inductor"  # torch.compile backend ("aot_eager", "eager": no code generation)
    accel_on_cpu: bool = False  # honour precision/compile on a CPU device too

    def __post_init__(self) -> None:
        if self.precision not in ("fp32", "bf16"):
            raise ConfigError(f"train.precision must be 'fp32' or 'bf16', got {self.precision!r}")
        if self.max_steps < 1:
            raise ConfigError(f"train.max_steps must be >= 1, got {self.max_steps}")
        if self.batch_size < 1:
            raise ConfigError(f"train.batch_size must be >= 1, got {self.batch_size}")
        if self.lr <= 0:
            raise ConfigError(f"train.lr must be positive, got {self.lr}")
        for name in ("log_every", "eval_every", "ckpt_every"):
            if getattr(self, name) < 1:
                raise ConfigError(f"train.{name} must be >= 1")


def lr_lambda(cfg: TrainConfig) -> Callable[[int], float]:
    """Multiplier of cfg.lr at optimiser step `s` (0-based), for torch's LambdaLR."""
    w = max(cfg.warmup_steps, 0)

    def f(s: int) -> float:
        s1 = s + 1
        warm = min(1.0, s1 / w) if w else 1.0
        if cfg.schedule == "constant":
            return warm
        if cfg.schedule == "noam":
            # Noam: linear warm-up then 1/sqrt decay, normalised to 1 at the end of warm-up.
            ww = max(w, 1)
            return min(s1 / ww, math.sqrt(ww / s1))
        if cfg.schedule == "exponential":
            return warm * cfg.decay_rate ** (max(s1 - w, 0) / max(cfg.decay_every, 1))
        # cosine from end of warm-up to max_steps, floored at min_lr_ratio
        span = max(cfg.max_steps - w, 1)
        prog = min(max(s1 - w, 0) / span, 1.0)
        return warm * (cfg.min_lr_ratio + (1 - cfg.min_lr_ratio) * 0.5 * (1 + math.cos(math.pi * prog)))

    return f


def step_seed(seed: int, step: int, rank: int = 0) -> int:
    """Deterministic 63-bit seed for (seed, step, rank)."""
    return (seed * 1_000_003 + step * 7919 + rank * 104_729) % (2**63 - 1)


class TrainTask:
    """Base class for what a model contributes to training.

    Subclasses set `kind`, fill `self.modules` (name -> nn.Module) and implement `batch` and
    `training_step`. Tasks with several optimisers (GANs) set `manual_optimization = True`
    and call `self.trainer.optimize(name, loss)` from `training_step`.
    """

    kind: str = "model"
    manual_optimization: bool = False

    def __init__(self) -> None:
        self.modules: dict[str, Any] = {}
        self.trainer: Trainer | None = None

    # -- required
    def batch(self, step: int, generator) -> Any:
        raise NotImplementedError

    def training_step(self, batch: Any, step: int) -> dict[str, Any]:
        """Return losses; the 'loss' entry is backpropagated unless manual_optimization."""
        raise NotImplementedError

    # -- optional
    def param_groups(self) -> dict[str, list]:
        """Optimiser name -> parameters, or torch parameter-group dicts (a group's own "lr" is
        scaled by the schedule like cfg.lr). Default: one optimiser 'main' over all modules."""
        params = [p for m in self.modules.values() for p in m.parameters() if p.requires_grad]
        return {"main": params}

    def evaluate(self, step: int, out_dir: Path) -> dict[str, float]:
        """Periodic evaluation / samples (plots, audio) written under out_dir."""
        return {}

    def checkpoint_meta(self) -> dict[str, Any]:
        """JSON-serialisable metadata stored in every checkpoint (config, tables, stats)."""
        return {}


@dataclass
class TrainResult:
    step: int
    status: Literal["finished", "interrupted"]
    checkpoint: Path | None
    last_losses: dict[str, float]


class _Progress:
    def __init__(self, total: int, start: int, stream=None, enabled: bool = True) -> None:
        self.total, self.start = total, start
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.t0 = time.monotonic()
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()

    def update(self, step: int, losses: dict[str, float], force: bool = False) -> None:
        if not self.enabled or not (self.tty or force):
            return
        done = step - self.start
        el = time.monotonic() - self.t0
        rate = done / el if el > 0 else 0.0
        eta = (self.total - step) / rate if rate > 0 else float("inf")
        loss = " ".join(f"{k} {v:.4g}" for k, v in list(losses.items())[:4])
        line = f"step {step}/{self.total} {loss} | {rate:.2f} it/s | ETA {_fmt_eta(eta)}"
        self.stream.write(("\r" + line + "\033[K") if self.tty else line + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _fmt_eta(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = int(s)
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


class Trainer:
    """Runs a TrainTask for cfg.max_steps, resuming from the newest checkpoint in run_dir."""

    def __init__(
        self,
        task: TrainTask,
        cfg: TrainConfig,
        run_dir: str | os.PathLike,
        run_config: dict[str, Any] | None = None,
        progress: bool = True,
        stream=None,
    ) -> None:
        import torch

        self.task, self.cfg = task, cfg
        self.run_dir = Path(run_dir)
        self.run_config = run_config
        self.device = torch.device(distributed.device_for(cfg.device))
        self.stop_requested = False  # this rank was asked to stop (SIGINT/SIGTERM)
        self._stop = False  # all ranks agree to stop before the next step
        self.step = 0
        self.rank, self.world_size = distributed.world()
        self.is_main = self.rank == 0
        if cfg.batch_size % self.world_size:
            raise ConfigError(f"train.batch_size {cfg.batch_size} (the global batch) must be a multiple "
                              f"of the {self.world_size} ranks")
        accel = self.device.type != "cpu" or cfg.accel_on_cpu
        self.autocast = cfg.precision == "bf16" and accel
        self.compiled = cfg.compile and accel
        self._progress_enabled = progress and self.is_main
        self._stream = stream
        task.trainer = self
        if cfg.num_threads:
            torch.set_num_threads(cfg.num_threads)
        for m in task.modules.values():
            m.to(self.device)
        if self.world_size > 1:
            distributed.init(cfg.device)
            for m in task.modules.values():
                distributed.sync_batchnorm(m)
        self.raw_modules = dict(task.modules)
        self.optimizers: dict[str, Any] = {}
        self.schedulers: dict[str, Any] = {}
        for name, params in task.param_groups().items():
            params = list(params)
            if not params:
                raise ConfigError(f"optimiser '{name}' has no trainable parameters")
            opt_cls = torch.optim.AdamW if cfg.optimizer == "adamw" else torch.optim.Adam
            opt = opt_cls(params, lr=cfg.lr, betas=tuple(cfg.betas), weight_decay=cfg.weight_decay)
            self.optimizers[name] = opt
            self.schedulers[name] = torch.optim.lr_scheduler.LambdaLR(opt, lr_lambda(cfg))
        self._wrap_modules()

    # ------------------------------------------------------------------ distributed
    def _wrap_modules(self) -> None:
        """DDP around every trainable module under torchrun, then torch.compile if asked."""
        import torch

        for name, m in list(self.task.modules.items()):
            if self.world_size > 1 and any(p.requires_grad for p in m.parameters()):
                from torch.nn.parallel import DistributedDataParallel as DDP

                ids = [self.device.index] if self.device.type == "cuda" else None
                m = DDP(m, device_ids=ids)
            self.task.modules[name] = torch.compile(m, backend=self.cfg.compile_backend) if self.compiled else m

    def shard(self, items) -> list:
        """This rank's contiguous share of the global batch `items` (all of it in one process).
        Tasks draw the global batch from the step's generator (the same on every rank) and
        load only their share."""
        return distributed.shard(items, self.rank, self.world_size)

    def _autocast(self, enabled: bool = True):
        import torch

        return torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=enabled and self.autocast)

    # ------------------------------------------------------------------ optimisation
    def clip(self, params) -> float | None:
        import torch

        params = [p for p in params if p.grad is not None]
        if self.cfg.grad_clip_value is not None:
            torch.nn.utils.clip_grad_value_(params, self.cfg.grad_clip_value)
        if self.cfg.grad_clip_norm is not None:
            return float(torch.nn.utils.clip_grad_norm_(params, self.cfg.grad_clip_norm))
        return None

    def optimize(self, name: str, loss) -> float | None:
        """Backward `loss`, clip, step optimiser `name` and its scheduler. Returns grad norm."""
        opt = self.optimizers[name]
        opt.zero_grad(set_to_none=True)
        with self._autocast(enabled=False):  # backward outside autocast (its ops follow forward's dtypes)
            loss.backward()
        gn = self.clip([p for g in opt.param_groups for p in g["params"]])
        opt.step()
        self.schedulers[name].step()
        return gn

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        import numpy as np
        import torch

        np_state = np.random.get_state()
        return {
            "kind": self.task.kind,
            "step": self.step,
            "modules": {k: m.state_dict() for k, m in self.raw_modules.items()},
            "optimizers": {k: o.state_dict() for k, o in self.optimizers.items()},
            "schedulers": {k: s.state_dict() for k, s in self.schedulers.items()},
            "rng": {
                "torch": torch.get_rng_state(),
                "numpy_keys": torch.from_numpy(np_state[1].astype(np.int64)),
                "numpy_pos": int(np_state[2]),
            },
            "meta": json.dumps(self.task.checkpoint_meta()),
            "train_config": json.dumps(self.run_config or {}),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        import numpy as np
        import torch

        if state.get("kind") != self.task.kind:
            raise ArtifactError(
                f"checkpoint is for a '{state.get('kind')}' model, this run trains '{self.task.kind}'"
            )
        for k, m in self.raw_modules.items():
            if k not in state["modules"]:
                raise ArtifactError(f"checkpoint lacks module '{k}'")
            m.load_state_dict(state["modules"][k])
        for k, o in self.optimizers.items():
            o.load_state_dict(state["optimizers"][k])
        for k, s in self.schedulers.items():
            s.load_state_dict(state["schedulers"][k])
        self.step = int(state["step"])
        rng = state["rng"]
        torch.set_rng_state(rng["torch"])
        np.random.set_state(("MT19937", rng["numpy_keys"].numpy().astype(np.uint32), rng["numpy_pos"], 0, 0.0))

    def save(self) -> Path | None:
        if not self.is_main:
            return None
        path = save_checkpoint(checkpoint_path(self.run_dir, self.step), self.state_dict())
        rotate_checkpoints(self.run_dir, self.cfg.keep_last, self.cfg.keep_every)
        return path

    def resume(self) -> bool:
        ck = latest_checkpoint(self.run_dir)
        if ck is None:
            return False
        self.load_state_dict(load_checkpoint(ck, map_location=str(self.device)))
        self._truncate_metrics(self.step)
        return True

    # ------------------------------------------------------------------ metrics
    @property
    def metrics_path(self) -> Path:
        return self.run_dir / "metrics.jsonl"

    def _truncate_metrics(self, step: int) -> None:
        """Drop metric lines logged after `step` (they will be recomputed identically)."""
        p = self.metrics_path
        if not (self.is_main and p.exists()):
            return
        keep = []
        for line in p.read_text(encoding="utf-8").splitlines():
            try:
                if json.loads(line).get("step", 0) <= step:
                    keep.append(line)
            except json.JSONDecodeError:
                continue  # a line torn by a crash
        write_text_atomic(p, "".join(x + "\n" for x in keep))

    def _log(self, record: dict[str, Any]) -> None:
        if not self.is_main:
            return
        with open(self.metrics_path, "a", encoding="utf-8") as f:
            f.write(json.dumps(record) + "\n")

    # ------------------------------------------------------------------ loop
    def _handle_signal(self, signum, frame) -> None:
        if self.stop_requested:  # second signal: stop now
            raise KeyboardInterrupt
        self.stop_requested = True

    def _agree(self, losses: dict[str, float]) -> dict[str, float]:
        """Under torchrun: losses averaged over ranks, and stop when any rank was signalled
        (ranks that stopped at different steps would wait for each other forever)."""
        if self.world_size <= 1:
            self._stop = self.stop_requested
            return losses
        vals, self._stop = distributed.all_mean(list(losses.values()), self.stop_requested)
        return dict(zip(losses, vals, strict=True))

    def _evaluate(self, step: int) -> dict[str, float]:
        """Task evaluation on rank 0 with the unwrapped modules (a DDP forward on one rank
        alone would wait for the others)."""
        import torch

        wrapped = dict(self.task.modules)
        self.task.modules.update(self.raw_modules)
        try:
            for m in self.task.modules.values():
                m.eval()
            with torch.no_grad():
                return self.task.evaluate(step, self.run_dir / "eval" / f"step-{step:08d}")
        finally:
            self.task.modules.update(wrapped)

    def fit(self) -> TrainResult:
        import torch

        if self.is_main:
            ensure_dir(self.run_dir)
            if self.run_config is not None:
                from text2behaviour.core.config import dumps_toml

                write_text_atomic(self.run_dir / "config.toml", dumps_toml(self.run_config))
        torch.manual_seed(self.cfg.seed)
        self.resume()
        old = {}
        in_main = _is_main_thread()
        if in_main:
            for sig in (signal.SIGINT, signal.SIGTERM):
                old[sig] = signal.getsignal(sig)
                signal.signal(sig, self._handle_signal)
        progress = _Progress(self.cfg.max_steps, self.step, self._stream, self._progress_enabled)
        last: dict[str, float] = {}
        status: Literal["finished", "interrupted"] = "finished"
        ckpt = latest_checkpoint(self.run_dir)  # the resumed one, if a finished run is fitted again
        try:
            while self.step < self.cfg.max_steps:
                if self._stop:
                    status = "interrupted"
                    break
                step = self.step + 1
                # the batch generator is the same on every rank (each keeps its share of the
                # global batch); the global RNG (dropout) differs per rank
                torch.manual_seed(step_seed(self.cfg.seed, step, self.rank))
                gen = torch.Generator().manual_seed(step_seed(self.cfg.seed, step))
                t0 = time.monotonic()
                batch = self.task.batch(step, gen)
                for m in self.task.modules.values():
                    m.train()
                with self._autocast():
                    losses = self.task.training_step(batch, step)
                if not self.task.manual_optimization:
                    loss = losses["loss"]
                    if not torch.isfinite(loss):
                        raise ArtifactError(f"loss became {float(loss)} at step {step}; lower train.lr")
                    gn = self.optimize("main", loss)
                    if gn is not None:
                        losses = {**losses, "grad_norm": gn}
                self.step = step
                last = self._agree({k: float(v.detach()) if hasattr(v, "detach") else float(v)
                                    for k, v in losses.items()})
                if step % self.cfg.log_every == 0 or step == self.cfg.max_steps:
                    lr = next(iter(self.optimizers.values())).param_groups[0]["lr"]
                    self._log({"step": step, **last, "lr": lr, "step_time_s": time.monotonic() - t0})
                    progress.update(step, last, force=True)
                else:
                    progress.update(step, last)
                if step % self.cfg.eval_every == 0 and self.is_main:
                    ev = self._evaluate(step)
                    if ev:
                        self._log({"step": step, "eval": ev})
                if step % self.cfg.ckpt_every == 0 or step == self.cfg.max_steps:
                    ckpt = self.save()
            if status == "interrupted" or self._stop:
                status = "interrupted"
                ckpt = self.save()
        except KeyboardInterrupt:
            status = "interrupted"
            ckpt = self.save()
        finally:
            progress.close()
            if in_main:
                for sig, h in old.items():
                    signal.signal(sig, h)
        distributed.shutdown()
        return TrainResult(step=self.step, status=status, checkpoint=ckpt, last_losses=last)


def _is_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def fit_task(build: Callable[[], TrainTask], cfg: TrainConfig, run_dir: str | os.PathLike,
             run_config: dict[str, Any] | None = None, progress: bool = True) -> TrainResult:
    """The end of every trainer's `train(config, data, run_dir, overrides, progress)`: seed torch
    from cfg.seed (initial weights do not depend on what ran before), join the torchrun process
    group, build the task (rank 0 first, so that it may fill caches the other ranks then read)
    and fit it in run_dir, resuming from the newest checkpoint there. run_config is written to
    run_dir/config.toml (usable again as --config)."""
    import torch

    torch.manual_seed(cfg.seed)
    distributed.init(cfg.device)
    with distributed.main_first():
        task = build()
    return Trainer(task, cfg, run_dir, run_config=run_config, progress=progress).fit()
