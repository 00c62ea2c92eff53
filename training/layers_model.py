"""The learned normals network: a compact U-Net with a global-context branch.

Input [N,4,H,W]: sRGB-encoded RGB in [0,1] and a mask plane (the object's
soft mask for an object crop, all zeros for a whole scene). Output [N,3,H,W]
camera-space normals in relight's axes (x right, y up, z toward the viewer),
signed; the app renormalises. H, W multiples of 32 (five 2x downsamplings).

The last layer starts at zero and a fixed bias of +z is added, so an
untrained net says "facing the viewer" everywhere and training learns the
departures from it. Full resolution only sees the head (as in model.py's
re-shader), which keeps a 320x240 forward near 1 GFLOP.
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from model import LEVELS, Down, conv

IN_CHANNELS = 4  # r, g, b (sRGB), mask
OUT_CHANNELS = 3


class NormalsNet(nn.Module):
    def __init__(self, widths=(24, 40, 64, 96, 144), dec=(96, 64, 40, 24), head=16):
        super().__init__()
        w = list(widths)
        self.enc = nn.ModuleList([nn.Sequential(Down(IN_CHANNELS, w[0]), conv(w[0], w[0]))])
        for i in range(1, LEVELS):
            self.enc.append(nn.Sequential(Down(w[i - 1], w[i]), conv(w[i], w[i])))
        self.mid = nn.Sequential(conv(w[-1], w[-1]), conv(w[-1], w[-1]))
        # Global context (which way is up, where the floor is, how the light
        # falls): the bottleneck's mean fed back to every position.
        self.glob = nn.Sequential(nn.Conv2d(w[-1], w[-1], 1), nn.ReLU(inplace=True), nn.Conv2d(w[-1], w[-1], 1))
        self.dec = nn.ModuleList()
        prev = w[-1]
        for i in range(LEVELS - 1):
            skip = w[LEVELS - 2 - i]
            self.dec.append(nn.Sequential(conv(prev + skip, dec[i]), conv(dec[i], dec[i])))
            prev = dec[i]
        self.head = nn.Sequential(conv(prev + IN_CHANNELS, head), nn.Conv2d(head, OUT_CHANNELS, 1))
        nn.init.zeros_(self.head[-1].weight)
        nn.init.zeros_(self.head[-1].bias)

    def forward(self, x):
        skips = []
        h = x
        for e in self.enc:
            h = e(h)
            skips.append(h)
        h = self.mid(skips.pop())
        h = h + self.glob(h.mean(dim=(2, 3), keepdim=True))
        for d in self.dec:
            h = F.interpolate(h, scale_factor=2.0, mode="nearest")
            h = d(torch.cat([h, skips.pop()], 1))
        h = F.interpolate(h, scale_factor=2.0, mode="nearest")
        n = self.head(torch.cat([h, x], 1))
        return n + torch.tensor([0.0, 0.0, 1.0], dtype=n.dtype).view(1, 3, 1, 1)
