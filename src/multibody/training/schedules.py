"""Learning-rate schedules."""

from __future__ import annotations

import torch
import torch.distributed as dist


def sample_step_decay(
    optimizer: torch.optim.Optimizer,
    batch_size: int,
    every_samples: int = 200_000,
    gamma: float = 0.7,
    min_lr: float = 1e-5,
) -> torch.optim.lr_scheduler.LambdaLR:
    """The authors' schedule: lr x ``gamma`` every ``every_samples`` training samples, floored
    at ``min_lr``. Stepped once per optimiser step of ``batch_size`` samples per process; under
    distributed training a step sees that many on every process, so the samples are counted
    over all of them (as the smoothness start is), and the decay does not depend on the GPU
    count."""
    if every_samples < 1 or batch_size < 1:
        raise ValueError("every_samples and batch_size must be >= 1")
    base = [group["lr"] for group in optimizer.param_groups]
    per_step = batch_size * (dist.get_world_size() if dist.is_available() and dist.is_initialized()
                             else 1)  # fmt: skip

    def factor(step: int, lr0: float) -> float:
        return max(gamma ** (step * per_step // every_samples), min_lr / lr0)

    return torch.optim.lr_scheduler.LambdaLR(
        optimizer, [lambda step, lr0=lr0: factor(step, lr0) for lr0 in base]
    )
