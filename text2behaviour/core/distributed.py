"""Data parallelism for the training loop (torchrun / DistributedDataParallel).

Under torchrun (WORLD_SIZE > 1) every rank runs the same loop. What makes N ranks compute the
same optimisation as one process with the same global batch:

- `train.batch_size` is the GLOBAL batch. Every rank draws the whole global batch from the
  same (seed, step) generator and keeps its own contiguous share (`shard`), so the ranks'
  shares differ, together are exactly the single-process batch, and the run does not depend
  on how many ranks it has (a run can resume on another number of ranks).
- DistributedDataParallel averages gradients over ranks: equal to the single-process gradient
  when each rank's loss is a mean with the same normaliser (equal shares; for masked
  per-frame losses, equal numbers of valid frames per rank, else each rank's frames weigh
  by its own count: the usual DDP behaviour).
- BatchNorm uses the statistics of the global batch (`sync_batchnorm`: torch's SyncBatchNorm
  on GPUs, `CPUSyncBatchNorm` below on CPUs, which torch's does not support).
- ActNorm's data initialisation pools all ranks' statistics (gesture/flows.py).
- Dropout masks come from the global RNG, seeded per (seed, step, rank): they cannot equal a
  single process's, so equivalence holds for dropout 0 only; with dropout the runs are
  equally valid draws.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator, Sequence
from typing import Any

from text2behaviour.core.errors import ConfigError

__all__ = ["world", "device_for", "init", "shutdown", "shard", "main_first", "all_mean",
           "any_flag", "sync_batchnorm", "CPUSyncBatchNorm"]

_OWNED = False  # this module initialised the process group (and so destroys it)


def world() -> tuple[int, int]:
    """(rank, world size) from torchrun's environment; (0, 1) outside torchrun."""
    try:
        return int(os.environ.get("RANK", "0")), int(os.environ.get("WORLD_SIZE", "1"))
    except ValueError as e:
        raise ConfigError(f"RANK / WORLD_SIZE must be integers ({e})") from e


def device_for(device: str) -> str:
    """A bare "cuda" means this rank's GPU (LOCAL_RANK) under torchrun."""
    if device == "cuda" and world()[1] > 1:
        return f"cuda:{int(os.environ.get('LOCAL_RANK', '0'))}"
    return device


def init(device: str = "cpu") -> bool:
    """Join the torchrun process group (NCCL on GPUs, gloo on CPUs); idempotent. True when
    running data-parallel."""
    global _OWNED
    if world()[1] <= 1:
        return False
    import torch
    import torch.distributed as dist

    if not dist.is_initialized():
        dev = torch.device(device_for(device))
        if dev.type == "cuda":
            torch.cuda.set_device(dev)
        dist.init_process_group("nccl" if dev.type == "cuda" else "gloo")
        _OWNED = True
    return True


def shutdown() -> None:
    """Leave the process group if `init` created it (all ranks wait for each other first)."""
    global _OWNED
    if not _OWNED:
        return
    import torch.distributed as dist

    if dist.is_initialized():
        dist.barrier()
        dist.destroy_process_group()
    _OWNED = False


def shard(items: Sequence[Any], rank: int, world_size: int) -> list[Any]:
    """This rank's contiguous share of a global batch (all of it in one process)."""
    n = len(items)
    if n % world_size:
        raise ConfigError(f"a global batch of {n} cannot be split evenly over {world_size} ranks; "
                          f"make train.batch_size a multiple of {world_size}")
    k = n // world_size
    return list(items[rank * k : (rank + 1) * k])


@contextlib.contextmanager
def main_first() -> Iterator[None]:
    """Rank 0 runs the body first (e.g. writes a cache), the others after it (and read it)."""
    import torch.distributed as dist

    active = dist.is_available() and dist.is_initialized()
    rank = dist.get_rank() if active else 0
    if active and rank != 0:
        dist.barrier()
    yield
    if active and rank == 0:
        dist.barrier()


def all_mean(values: list[float], flag: bool) -> tuple[list[float], bool]:
    """Mean of `values` over ranks and whether any rank raised `flag` (one collective)."""
    import torch
    import torch.distributed as dist

    t = torch.tensor([float(flag), *values], dtype=torch.float64)
    backend = dist.get_backend()
    if backend == "nccl":
        t = t.cuda()
    dist.all_reduce(t)
    t = t.cpu()
    return [float(v) / dist.get_world_size() for v in t[1:]], bool(t[0] > 0)


def any_flag(flag: bool) -> bool:
    return all_mean([], flag)[1]


def sync_batchnorm(module):
    """Replace BatchNorm layers by ones that use the global batch's statistics (same
    parameters and buffers, so state dicts and optimisers are unaffected)."""
    from torch import nn

    if next((p.device.type for p in module.parameters()), "cpu") == "cuda":
        return nn.SyncBatchNorm.convert_sync_batchnorm(module)
    for name, child in module.named_children():
        if isinstance(child, nn.modules.batchnorm._BatchNorm) and not isinstance(child, nn.SyncBatchNorm):
            new = CPUSyncBatchNorm(child.num_features, child.eps, child.momentum, child.affine,
                                   child.track_running_stats)
            if child.affine:
                new.weight, new.bias = child.weight, child.bias
            if child.track_running_stats:
                new.running_mean, new.running_var = child.running_mean, child.running_var
                new.num_batches_tracked = child.num_batches_tracked
            new.train(child.training)
            setattr(module, name, new)
        else:
            sync_batchnorm(child)
    return module


def _batchnorm_base():
    from torch import nn

    return nn.modules.batchnorm._BatchNorm


class CPUSyncBatchNorm(_batchnorm_base()):
    """BatchNorm over the global batch for CPU (gloo) data parallelism: per-channel sums and
    counts are all-reduced with an autograd-aware all-reduce, so gradients flow to every
    rank's inputs as in one process. Eval mode and one process: plain batch norm."""

    def _check_input_dim(self, x) -> None:
        if x.dim() < 2:
            raise ValueError(f"expected at least 2-D input, got {x.dim()}-D")

    def forward(self, x):
        import torch
        import torch.distributed as dist
        from torch.distributed.nn.functional import all_reduce

        self._check_input_dim(x)
        if not (self.training and dist.is_available() and dist.is_initialized()
                and dist.get_world_size() > 1):
            return super().forward(x)
        c = x.shape[1]
        dims = [0, *range(2, x.dim())]
        xd = x.double()  # one pass of sums; float64 keeps E[x^2] - E[x]^2 accurate
        n = xd.new_tensor([x.numel() / c])
        stats = all_reduce(torch.cat([xd.sum(dims), (xd * xd).sum(dims), n]))
        count = stats[-1]
        mean = stats[:c] / count
        var = (stats[c : 2 * c] / count - mean * mean).clamp_min(0.0)
        mean, var = mean.to(x.dtype), var.to(x.dtype)
        if self.track_running_stats:
            with torch.no_grad():
                self.num_batches_tracked.add_(1)
                m = self.momentum if self.momentum is not None else 1.0 / float(self.num_batches_tracked)
                self.running_mean.mul_(1 - m).add_(m * mean.detach())
                self.running_var.mul_(1 - m).add_(m * var.detach() * float(count / (count - 1).clamp_min(1)))
        shape = [1, c] + [1] * (x.dim() - 2)
        y = (x - mean.view(shape)) * torch.rsqrt(var.view(shape) + self.eps)
        if self.affine:
            y = y * self.weight.view(shape) + self.bias.view(shape)
        return y
