"""The 3-D convolutional autoencoder whose encoder E_phi gives every node its shape code.

The encoder is the paper's (Sec. IV-B), layer for layer: Conv3D(1, 32, 5) - ELU - MaxPool(2) -
Conv3D(32, 32, 3) - ELU - MaxPool(2) - FC(32*6*6*6, 12); a 32^3 grid shrinks 32 -> 28 -> 14 ->
12 -> 6. The decoder is ours: a mirror of transposed convolutions back to 32^3 logits, kept
light so that pretraining takes minutes on two CPU cores.

``encode_sparse`` computes exactly the same codes faster for inference. An object fills a
small part of its fixed-size cube, and every convolution output whose window sees only empty
voxels equals a constant (the bias, then a constant of the second layer), so only the
first layer's windows touching the object's bounding box are convolved and the rest is filled
in; ELU is monotonic, so pooling before it gives the same values on an eighth of the elements.
Pooling is three pairwise maxima over strided views (exactly ``max_pool3d``'s values, several
times faster on this CPU than the library kernel for these small maps), and the second layer
runs channels-last. The test suite checks it against ``forward``.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

GRID = 32


def _pool2(x: torch.Tensor) -> torch.Tensor:
    """2x2x2 max pooling (stride 2, floor) of the last three dimensions."""
    d, h, w = (2 * (n // 2) for n in x.shape[-3:])
    x = x[..., :d, :h, :w]
    x = torch.maximum(x[..., 0::2, :, :], x[..., 1::2, :, :])
    x = torch.maximum(x[..., :, 0::2, :], x[..., :, 1::2, :])
    return torch.maximum(x[..., 0::2], x[..., 1::2])


class ShapeEncoder(nn.Module):
    """E_phi: a (B, 1, 32, 32, 32) occupancy grid -> (B, 12) code."""

    def __init__(self, code: int = 12) -> None:
        super().__init__()
        self.layers = nn.Sequential(
            nn.Conv3d(1, 32, 5), nn.ELU(), nn.MaxPool3d(2),
            nn.Conv3d(32, 32, 3), nn.ELU(), nn.MaxPool3d(2),
            nn.Flatten(), nn.Linear(32 * 6 * 6 * 6, code))

    @property
    def conv1(self) -> nn.Conv3d:
        return self.layers[0]

    @property
    def conv2(self) -> nn.Conv3d:
        return self.layers[3]

    @property
    def fc(self) -> nn.Linear:
        return self.layers[7]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers(x)

    @torch.inference_mode()
    def encode_sparse(self, grids: np.ndarray | torch.Tensor) -> torch.Tensor:
        """Codes of (B, 32, 32, 32) binary grids, equal to ``forward`` (see module doc).

        The first layer runs per object on the windows that see its bounding box (a crop of
        a few thousand voxels instead of 32^3); the second layer runs once on the whole
        batch: its input is small (14^3) and one batched call costs less than one call per
        object on crops of varying shapes."""
        g = torch.as_tensor(np.asarray(grids), dtype=torch.float32)
        if g.ndim == 5:
            g = g[:, 0]
        b1 = self.conv1.bias.view(32, 1, 1, 1)
        const_p1 = nn.functional.elu(self.conv1.bias).view(1, 32, 1, 1, 1)
        p1 = const_p1.expand(len(g), 32, 14, 14, 14).clone()
        for i, grid in enumerate(g):
            occ = torch.nonzero(grid)
            if not len(occ):
                continue
            lo, hi = occ.min(dim=0).values, occ.max(dim=0).values
            a = torch.clamp(lo - 4, min=0)  # first conv1 output whose window sees the box
            b = torch.clamp(hi, max=27)  # ... and the last
            pa, pb = a // 2, b // 2  # pooled cells touching them
            # conv1 outputs of those pooled cells: the bias where the window is empty.
            s0, s1 = 2 * pa, 2 * pb + 2
            f1 = b1.expand(32, *(s1 - s0).tolist()).clone()
            crop = grid[a[0]:b[0] + 5, a[1]:b[1] + 5, a[2]:b[2] + 5]
            o = a - s0
            e = o + (b - a + 1)
            f1[:, o[0]:e[0], o[1]:e[1], o[2]:e[2]] = self.conv1(crop[None, None])[0]
            p1[i, :, pa[0]:pb[0] + 1, pa[1]:pb[1] + 1, pa[2]:pb[2] + 1] = \
                nn.functional.elu(_pool2(f1))
        p1 = p1.contiguous(memory_format=torch.channels_last_3d)
        p2 = nn.functional.elu(_pool2(self.conv2(p1)))
        return self.fc(p2.contiguous().flatten(1))


DECODER_CHANNELS = (64, 48, 24)


class ShapeDecoder(nn.Module):
    """12-d code -> (B, 1, 32, 32, 32) occupancy logits: a 4^3 map of ``channels[0]`` and
    three stride-2 transposed convolutions (4 -> 8 -> 16 -> 32)."""

    def __init__(self, code: int = 12, channels: tuple[int, int, int] = DECODER_CHANNELS
                 ) -> None:
        super().__init__()
        c0, c1, c2 = channels
        self.channels = tuple(channels)
        self.fc = nn.Linear(code, c0 * 4 * 4 * 4)
        self.layers = nn.Sequential(
            nn.ELU(), nn.Unflatten(1, (c0, 4, 4, 4)),
            nn.ConvTranspose3d(c0, c1, 4, stride=2, padding=1), nn.ELU(),  # 8
            nn.ConvTranspose3d(c1, c2, 4, stride=2, padding=1), nn.ELU(),  # 16
            nn.ConvTranspose3d(c2, 1, 4, stride=2, padding=1))  # 32

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return self.layers(self.fc(z))


class ShapeAutoencoder(nn.Module):
    """Encoder + decoder, trained to reconstruct object grids."""

    def __init__(self, code: int = 12, channels: tuple[int, int, int] = DECODER_CHANNELS
                 ) -> None:
        super().__init__()
        self.encoder = ShapeEncoder(code)
        self.decoder = ShapeDecoder(code, channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.decoder(self.encoder(x))

    @classmethod
    def from_state_dict(cls, state: dict[str, torch.Tensor]) -> ShapeAutoencoder:
        """The autoencoder a saved state dict belongs to (decoder widths read off its
        tensors, so weights from an earlier, narrower decoder still load)."""
        code = int(state["encoder.layers.7.weight"].shape[0])
        channels = (int(state["decoder.fc.weight"].shape[0]) // 64,
                    int(state["decoder.layers.2.weight"].shape[1]),
                    int(state["decoder.layers.4.weight"].shape[1]))
        model = cls(code, channels)
        model.load_state_dict(state)
        return model


def layer_shapes(model: ShapeEncoder) -> list[tuple[str, tuple[int, ...]]]:
    """(layer, output shape) for one 32^3 grid: the architecture as the paper states it."""
    x = torch.zeros(1, 1, GRID, GRID, GRID)
    out = []
    with torch.no_grad():
        for layer in model.layers:
            x = layer(x)
            out.append((type(layer).__name__, tuple(x.shape[1:])))
    return out


def iou(logits: torch.Tensor, target: torch.Tensor, threshold: float = 0.5) -> torch.Tensor:
    """Per-sample IoU of the reconstruction (sigmoid > threshold) with the target grid."""
    pred = torch.sigmoid(logits) > threshold
    tgt = target > 0.5
    inter = (pred & tgt).flatten(1).sum(1).float()
    union = (pred | tgt).flatten(1).sum(1).float()
    return torch.where(union > 0, inter / union.clamp(min=1), torch.ones_like(union))
