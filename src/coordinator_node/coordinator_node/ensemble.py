"""Several networks of one architecture, trained alike from different seeds, as one policy.

Why: a single HetGNN's object choice on held-out layouts flattens with more data (0.885 ->
0.896 for twice the pairs, docs/coordinator.md), but networks trained from different seeds
err on different graphs: three members' mean chose 0.909 held out. The numpy decision pass
runs the members stacked along a leading axis (``hetgnn_inference``): one pass's operations,
with the members' arithmetic. ``model.members`` in coordinator.yaml sets how many are
trained; member k uses ``train.seed + k`` for its initialisation, batch order and code
jitter, and all share one validation split (``train.seed``), so that the ensemble's
validation figures are clean.

Weights file: ``{"arch": ..., "members": [state_dict, ...]}``; a single network's file keeps
``{"model": state_dict}`` and loads as before.
"""

from __future__ import annotations

import torch
from torch import nn
from torch_geometric.data import HeteroData


class Ensemble(nn.Module):
    """The members' mean object score and mean push logit, per current node."""

    def __init__(self, members: list[nn.Module]) -> None:
        super().__init__()
        if not members:
            raise ValueError("an ensemble needs at least one member")
        self.members = nn.ModuleList(members)

    def forward(self, data: HeteroData) -> tuple[torch.Tensor, torch.Tensor]:
        outs = [m(data) for m in self.members]
        return (torch.stack([o[0] for o in outs]).mean(0),
                torch.stack([o[1] for o in outs]).mean(0))


def member_states(state: dict) -> list[dict] | None:
    """The members' state dicts of a loaded weights file, or None for a single network."""
    members = state.get("members") if isinstance(state, dict) else None
    if members is None:
        return None
    if not isinstance(members, list) or not members:
        raise ValueError("weights file: 'members' must be a non-empty list of state dicts")
    return members
