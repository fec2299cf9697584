"""Where training runs: the device, and this process's place in a torchrun job.

Under ``torchrun`` (WORLD_SIZE > 1 in the environment) :meth:`Distributed.from_env` joins
the process group (gloo on the CPU, nccl on CUDA, device ``cuda:LOCAL_RANK``); loss sums are
all-reduced with :meth:`Distributed.sum` and the model is wrapped in
DistributedDataParallel by :meth:`Distributed.wrap`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import torch
from torch import Tensor, nn

from riotlog.errors import RiotlogError


def env_rank() -> int:
    """This process's rank in a torchrun job (torchrun's ``RANK``; 0 outside one): the one
    place it is read, for :meth:`Distributed.from_env` and for what runs before it (the
    run's lock, which rank 0 alone holds) or after it (the CLI's summary line)."""
    return int(os.environ.get("RANK", "0"))


@dataclass
class Distributed:
    """This process's place in a torchrun job (world 1 when not under one)."""

    rank: int = 0
    world: int = 1
    local_rank: int = 0
    owned: bool = False
    reduce_device: torch.device = field(default_factory=lambda: torch.device("cpu"))

    @property
    def main(self) -> bool:
        return self.rank == 0

    @classmethod
    def from_env(cls, device_spec: str) -> Distributed:
        world = int(os.environ.get("WORLD_SIZE", "1"))
        if world <= 1:
            return cls()
        import torch.distributed as dist

        rank = env_rank()
        local_rank = int(os.environ.get("LOCAL_RANK", "0"))
        cuda = _wants_cuda(device_spec)
        owned = False
        if not dist.is_initialized():
            if cuda:
                torch.cuda.set_device(local_rank)
            dist.init_process_group(backend="nccl" if cuda else "gloo")
            owned = True
        red = torch.device("cuda", local_rank) if dist.get_backend() == "nccl" else torch.device("cpu")
        return cls(rank=rank, world=dist.get_world_size(), local_rank=local_rank, owned=owned, reduce_device=red)

    def sum(self, *values: Tensor) -> list[float]:
        t = torch.stack([v.to(self.reduce_device, torch.float64) for v in values])
        if self.world > 1:
            import torch.distributed as dist

            dist.all_reduce(t, op=dist.ReduceOp.SUM)
        return [float(v) for v in t.tolist()]

    def barrier(self) -> None:
        if self.world > 1:
            import torch.distributed as dist

            dist.barrier()

    def wrap(self, module: nn.Module, device: torch.device) -> nn.Module:
        if self.world <= 1:
            return module
        from torch.nn.parallel import DistributedDataParallel as DDP

        ids = [device.index] if device.type == "cuda" else None
        # the only buffers are the constant position encodings: nothing to broadcast
        return DDP(module, device_ids=ids)

    def close(self, sync: bool = True) -> None:
        """Leave the group this process made (a group the caller made stays). ``sync``: first
        wait until every rank is past its last collective (a rank that leaves while a peer
        still talks to it can abort that peer's gloo threads); not on an error, where the peers
        may never come.

        Either way the DistributedDataParallel wrappers :meth:`wrap` made are collected first:
        a wrapper sits in a reference cycle (its reducer's hooks), so only the garbage
        collector frees it, and one freed after the group is gone, or while the interpreter
        shuts down, aborts the process ("terminate called without an active exception")."""
        if self.world > 1:
            import gc

            gc.collect()
        if self.owned:
            import torch.distributed as dist

            if sync:
                dist.barrier()
            dist.destroy_process_group()
            self.owned = False


def _wants_cuda(spec: str) -> bool:
    return (spec == "auto" and torch.cuda.is_available()) or spec.startswith("cuda")


def resolve_device(spec: str, local_rank: int = 0) -> torch.device:
    """``auto`` -> CUDA if available, else CPU; a bare ``cuda`` -> ``cuda:LOCAL_RANK``."""
    if spec == "auto":
        spec = "cuda" if torch.cuda.is_available() else "cpu"
    try:
        device = torch.device(spec)
    except RuntimeError as exc:
        raise RiotlogError(f"config train.device {spec!r}: not a torch device ({exc})") from exc
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise RiotlogError(f"config train.device {spec!r}: CUDA is not available here")
        if device.index is None:
            device = torch.device("cuda", local_rank)
    return device
