"""A compact U-Net in plain torch with a target head and a part head.

Input: 4 channels (RGB in [0, 1], depth in units of 10 m clipped at 3), any size divisible
by 8. Output: logits of the target labels and of the part labels at the input size.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn
from torch.nn import functional as F

__all__ = ["DEPTH_SCALE_M", "SegNet", "to_input"]

DEPTH_SCALE_M = 10.0
"""Depth is fed to the network in units of this many metres, clipped at 3."""


def _block(cin: int, cout: int, dilation: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, padding=dilation, dilation=dilation, bias=False),
        nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
        nn.Conv2d(cout, cout, 3, padding=dilation, dilation=dilation, bias=False),
        nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
    )


class SegNet(nn.Module):
    """U-Net whose first convolution halves the resolution (CPU budget); dilated bottleneck.

    The decoder stops at half resolution and the logits are upsampled bilinearly.

    Parameters
    ----------
    n_targets, n_parts
        Labels of each head, background included.
    widths
        Channels at the half, quarter and eighth resolution.
    """

    def __init__(self, n_targets: int, n_parts: int,
                 widths: Sequence[int] = (16, 32, 48)) -> None:
        super().__init__()
        w1, w2, w3 = (int(w) for w in widths)
        self.n_targets, self.n_parts, self.widths = n_targets, n_parts, (w1, w2, w3)
        self.stem = nn.Sequential(nn.Conv2d(4, w1, 3, stride=2, padding=1, bias=False),
                                  nn.BatchNorm2d(w1), nn.ReLU(inplace=True))
        self.enc1 = _block(w1, w1)
        self.enc2 = _block(w1, w2)
        self.enc3 = _block(w2, w3, dilation=2)
        self.dec2 = _block(w3 + w2, w2)
        self.dec1 = _block(w2 + w1, w1)
        self.head = nn.Conv2d(w1, n_targets + n_parts, 1)

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """Target and part logits (N x labels x H x W)."""
        e1 = self.enc1(self.stem(x))
        e2 = self.enc2(F.max_pool2d(e1, 2))
        e3 = self.enc3(F.max_pool2d(e2, 2))
        d2 = self.dec2(torch.cat([F.interpolate(e3, size=e2.shape[2:], mode="nearest"), e2], 1))
        d1 = self.dec1(torch.cat([F.interpolate(d2, size=e1.shape[2:], mode="nearest"), e1], 1))
        out = F.interpolate(self.head(d1), size=x.shape[2:], mode="bilinear",
                            align_corners=False)
        return out[:, : self.n_targets], out[:, self.n_targets:]


def to_input(rgb: Tensor, depth: Tensor) -> Tensor:
    """Network input from uint8 RGB (N x H x W x 3) and metric depth (N x H x W)."""
    x = rgb.permute(0, 3, 1, 2).float() / 255.0
    d = (depth.float() / DEPTH_SCALE_M).clamp(0.0, 3.0).unsqueeze(1)
    return torch.cat([x, d], 1)
