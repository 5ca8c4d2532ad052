"""A compact U-Net in plain torch with a target head and a part head.

Input: 4 channels (RGB in [0, 1], depth in units of 10 m clipped at 3), any size. Output:
logits of the target labels and of the part labels at the input size.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn
from torch.nn import functional as F

from lsg_db import ValidationError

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


class _Context(nn.Module):
    """Coarse levels (1/16, 1/32 and a pooled global vector) added back into the 1/8 map.

    Their receptive field is the whole frame, which is what tells a car's front from its
    back (hood from trunk, front-left door from rear-right door). The last convolution starts
    at zero, so a network grown from one without context computes what it computed before.
    """

    def __init__(self, w3: int, w4: int, w5: int) -> None:
        super().__init__()
        self.enc4 = _block(w3, w4)
        self.enc5 = _block(w4, w5)
        self.glob = nn.Sequential(nn.Conv2d(w5, w5, 1), nn.ReLU(inplace=True))
        self.fuse = nn.Sequential(nn.Conv2d(w5 + w5 + w4, w4, 1, bias=False),
                                  nn.BatchNorm2d(w4), nn.ReLU(inplace=True),
                                  nn.Conv2d(w4, w4, 3, padding=1, bias=False),
                                  nn.BatchNorm2d(w4), nn.ReLU(inplace=True))
        self.out = nn.Conv2d(w4, w3, 1)
        for p in self.out.parameters():
            nn.init.zeros_(p)

    def forward(self, e3: Tensor) -> Tensor:
        e4 = self.enc4(F.max_pool2d(e3, 2, ceil_mode=True))
        e5 = self.enc5(F.max_pool2d(e4, 2, ceil_mode=True))
        g = self.glob(F.adaptive_avg_pool2d(e5, 1)).expand(-1, -1, *e4.shape[2:])
        up5 = F.interpolate(e5, size=e4.shape[2:], mode="bilinear", align_corners=False)
        c = self.out(self.fuse(torch.cat([e4, up5, g], 1)))
        return e3 + F.interpolate(c, size=e3.shape[2:], mode="bilinear", align_corners=False)


class SegNet(nn.Module):
    """U-Net whose first convolution halves the resolution (CPU budget); dilated bottleneck.

    The decoder stops at half resolution and the logits are upsampled bilinearly.

    Parameters
    ----------
    n_targets, n_parts
        Labels of each head, background included.
    widths
        Channels at the half, quarter and eighth resolution, optionally followed by those of
        the context levels at 1/16 and 1/32 (five widths in all).
    coarse
        Add logits computed at a quarter of the resolution from the decoder's quarter map and
        the (context) eighth map, so class evidence from far away reaches the heads without
        passing the narrow half-resolution layer. Starts at zero, like the context.

    Raises
    ------
    ValidationError
        If ``widths`` has neither three nor five positive entries.
    """

    def __init__(self, n_targets: int, n_parts: int,
                 widths: Sequence[int] = (16, 32, 48), *, coarse: bool = False) -> None:
        super().__init__()
        ws = tuple(int(w) for w in widths)
        if len(ws) not in (3, 5) or min(ws) < 1:
            raise ValidationError(f"widths must be 3 or 5 positive channel counts, got {ws}",
                                  field="widths")
        w1, w2, w3 = ws[:3]
        self.n_targets, self.n_parts, self.widths = n_targets, n_parts, ws
        self.stem = nn.Sequential(nn.Conv2d(4, w1, 3, stride=2, padding=1, bias=False),
                                  nn.BatchNorm2d(w1), nn.ReLU(inplace=True))
        self.enc1 = _block(w1, w1)
        self.enc2 = _block(w1, w2)
        self.enc3 = _block(w2, w3, dilation=2)
        self.context = _Context(w3, ws[3], ws[4]) if len(ws) == 5 else None
        self.dec2 = _block(w3 + w2, w2)
        self.dec1 = _block(w2 + w1, w1)
        self.head = nn.Conv2d(w1, n_targets + n_parts, 1)
        self.coarse: nn.Conv2d | None = None
        if coarse:
            self.coarse = nn.Conv2d(w2 + w3, n_targets + n_parts, 1)
            for p in self.coarse.parameters():
                nn.init.zeros_(p)

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """Target and part logits (N x labels x H x W)."""
        e1 = self.enc1(self.stem(x))
        e2 = self.enc2(F.max_pool2d(e1, 2))
        e3 = self.enc3(F.max_pool2d(e2, 2))
        if self.context is not None:
            e3 = self.context(e3)
        up3 = F.interpolate(e3, size=e2.shape[2:], mode="nearest")
        d2 = self.dec2(torch.cat([up3, e2], 1))
        d1 = self.dec1(torch.cat([F.interpolate(d2, size=e1.shape[2:], mode="nearest"), e1], 1))
        logits = self.head(d1)
        if self.coarse is not None:
            c = self.coarse(torch.cat([d2, F.interpolate(e3, size=e2.shape[2:], mode="bilinear",
                                                         align_corners=False)], 1))
            logits = logits + F.interpolate(c, size=e1.shape[2:], mode="bilinear",
                                            align_corners=False)
        out = F.interpolate(logits, size=x.shape[2:], mode="bilinear", align_corners=False)
        return out[:, : self.n_targets], out[:, self.n_targets:]


def to_input(rgb: Tensor, depth: Tensor) -> Tensor:
    """Network input from uint8 RGB (N x H x W x 3) and metric depth (N x H x W)."""
    x = rgb.permute(0, 3, 1, 2).float() / 255.0
    d = (depth.float() / DEPTH_SCALE_M).clamp(0.0, 3.0).unsqueeze(1)
    return torch.cat([x, d], 1)
