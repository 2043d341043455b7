"""Shared helper of the training jobs: random batch indices."""

from __future__ import annotations

import torch


def random_indices(generator: torch.Generator, count: int, batch_size: int) -> torch.Tensor:
    """(batch_size,) long indices drawn uniformly from [0, count) with the job's generator."""
    return torch.randint(0, count, (batch_size,), generator=generator)
