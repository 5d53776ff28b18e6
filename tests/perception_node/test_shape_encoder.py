"""The shape encoder is the paper's, layer for layer, and its fast path is exact.

E_phi (Sec. IV-B): Conv3D(1, 32, 5) - ELU - MaxPool(2) - Conv3D(32, 32, 3) - ELU - MaxPool(2)
- FC(32*6*6*6, 12), so a 32^3 grid goes 32 -> 28 -> 14 -> 12 -> 6 -> 12 numbers.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from perception_node.pipeline import load_encoder
from perception_node.shape_encoder import ShapeAutoencoder, ShapeEncoder, layer_shapes


def test_encoder_layers_and_shapes():
    enc = ShapeEncoder()
    shapes = layer_shapes(enc)
    for name, shape in shapes:
        print(f"{name:10s} {shape}")
    assert shapes == [
        ("Conv3d", (32, 28, 28, 28)), ("ELU", (32, 28, 28, 28)),
        ("MaxPool3d", (32, 14, 14, 14)), ("Conv3d", (32, 12, 12, 12)),
        ("ELU", (32, 12, 12, 12)), ("MaxPool3d", (32, 6, 6, 6)),
        ("Flatten", (6912,)), ("Linear", (12,))]
    c1, c2, fc = enc.layers[0], enc.layers[3], enc.layers[7]
    assert (c1.in_channels, c1.out_channels, c1.kernel_size) == (1, 32, (5, 5, 5))
    assert (c2.in_channels, c2.out_channels, c2.kernel_size) == (32, 32, (3, 3, 3))
    assert (fc.in_features, fc.out_features) == (32 * 6 * 6 * 6, 12)
    assert all(p.kernel_size == 2 for p in enc.layers if isinstance(p, nn.MaxPool3d))
    assert ShapeAutoencoder()(torch.zeros(2, 1, 32, 32, 32)).shape == (2, 1, 32, 32, 32)


def test_sparse_encoding_equals_the_network():
    torch.manual_seed(0)
    enc = ShapeEncoder().eval()
    for p in enc.parameters():
        p.data.normal_(0, 0.1)
    rng = np.random.default_rng(0)
    grids = np.zeros((6, 32, 32, 32), bool)
    for g in grids[:4]:
        lo = rng.integers(0, 20, 3)
        size = rng.integers(1, 12, 3)
        g[lo[0]:lo[0] + size[0], lo[1]:lo[1] + size[1], lo[2]:lo[2] + size[2]] = True
    grids[4] = True  # full
    grids[5, 0, 31, 0] = grids[5, 31, 0, 31] = True  # opposite corners
    with torch.no_grad():
        dense = enc(torch.from_numpy(grids[:, None].astype(np.float32)))
    assert torch.allclose(enc.encode_sparse(grids), dense, atol=1e-4)
    assert torch.allclose(enc.encode_sparse(np.zeros((1, 32, 32, 32), bool)),
                          enc(torch.zeros(1, 1, 32, 32, 32)).detach(), atol=1e-5)


def test_shipped_encoder_loads():
    enc = load_encoder()
    assert isinstance(enc, ShapeEncoder)
    assert enc.encode_sparse(np.ones((1, 32, 32, 32), bool)).shape == (1, 12)
