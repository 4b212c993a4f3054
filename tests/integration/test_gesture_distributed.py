"""ActNorm's data initialisation under data parallelism: two gloo processes with different
batches must end up with the same parameters, equal to the pooled statistics."""

import os

import torch
import torch.distributed as dist
import torch.multiprocessing as mp


def _worker(rank, init_file, out_dir):
    torch.set_num_threads(1)
    dist.init_process_group("gloo", init_method=f"file://{init_file}", rank=rank, world_size=2)
    from text2behaviour.gesture.flows import ActNorm

    g = torch.Generator().manual_seed(rank)
    x = torch.randn(4, 5, 3, generator=g) * (rank + 1) + 3 * rank
    a = ActNorm(3)
    a.train()
    a(x)
    torch.save({"bias": a.bias.detach(), "logs": a.logs.detach(), "x": x}, os.path.join(out_dir, f"r{rank}.pt"))
    dist.destroy_process_group()


def test_actnorm_init_is_synchronised_across_ranks(tmp_path):
    mp.spawn(_worker, args=(str(tmp_path / "init"), str(tmp_path)), nprocs=2, join=True)
    r0, r1 = (torch.load(tmp_path / f"r{k}.pt") for k in (0, 1))
    assert torch.allclose(r0["bias"], r1["bias"]) and torch.allclose(r0["logs"], r1["logs"])
    pooled = torch.cat([r0["x"], r1["x"]]).reshape(-1, 3)
    assert torch.allclose(-r0["bias"], pooled.mean(0), atol=1e-5)
    assert torch.allclose(torch.exp(-r0["logs"]), pooled.std(0, unbiased=False), atol=1e-5)
