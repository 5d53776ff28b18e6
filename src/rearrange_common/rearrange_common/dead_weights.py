"""Zeroing the weights weight decay has left decaying towards zero (they make CPUs crawl)."""

from __future__ import annotations

import torch
from torch import nn

# Weight decay leaves the weights no gradient reaches (about 12% of HetGNN's) decaying towards
# zero for ever: below ~1e-30 they make every product with them a denormal number, which this
# CPU computes some 60 times slower (a 7x64 by 64x384 matmul: 18 us -> 1 ms). Below this they
# change no float32 result (each contributes under 1e-13 of a unit activation), so they are
# set to exactly zero on loading and before saving.
DEAD_WEIGHT = 1e-20


@torch.no_grad()
def zero_dead_weights(model: nn.Module) -> int:
    """Sets the parameters and buffers smaller than DEAD_WEIGHT to 0; returns how many."""
    count = 0
    for p in [*model.parameters(), *model.buffers()]:
        if p.is_floating_point():
            dead = (p.abs() < DEAD_WEIGHT) & (p != 0)
            if dead.any():
                count += int(dead.sum())
                p[dead] = 0.0
    return count
