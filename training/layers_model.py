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
    def __init__(self, widths=(24, 40, 64, 96, 144), dec=(96, 64, 40, 24), head=16,
                 in_channels=IN_CHANNELS, out_channels=OUT_CHANNELS):
        super().__init__()
        w = list(widths)
        self.in_channels, self.out_channels = in_channels, out_channels
        self.enc = nn.ModuleList([nn.Sequential(Down(in_channels, w[0]), conv(w[0], w[0]))])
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
        self.head = nn.Sequential(conv(prev + in_channels, head), nn.Conv2d(head, out_channels, 1))
        nn.init.zeros_(self.head[-1].weight)
        nn.init.zeros_(self.head[-1].bias)

    def features(self, x):
        """The U-Net's raw output (the head's last layer, before any bias)."""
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
        return self.head(torch.cat([h, x], 1))

    def forward(self, x):
        n = self.features(x)
        return n + torch.tensor([0.0, 0.0, 1.0], dtype=n.dtype).view(1, 3, 1, 1)


# Rec. 709 luminance weights: the app's `color::luminance`.
LUM = (0.2126, 0.7152, 0.0722)
# The untrained intrinsic net's shading luminance (inverse 1/(1+S) = 2/3).
S0 = 0.5


class IntrinsicNet(NormalsNet):
    """The learned intrinsic decomposition, with the normals net's body.

    Input [N,3,H,W] sRGB in [0,1] (no mask: the app decomposes scenes and
    object crops alike). Output [N,4,H,W]: channel 0 the inverse shading
    luminance 1/(1+L) in (0,1) (the encoding of Careaga and Aksoy's
    intrinsic nets, extended), channels 1-3 the shading's chromaticity,
    linear RGB with luminance 1, so RGB shading = L * chroma and the
    light's colour lands in the shading. Albedo is image / shading (the app
    computes it, keeping the pipeline's albedo * shading == image exact).
    """

    def __init__(self, **kw):
        super().__init__(in_channels=3, out_channels=4, **kw)

    def forward(self, x):
        h = self.features(x)
        inv = torch.sigmoid(h[:, :1] + float(torch.log(torch.tensor(1.0 / S0))))
        e = torch.exp(h[:, 1:4].clamp(-4.0, 4.0))
        lum = e[:, :1] * LUM[0] + e[:, 1:2] * LUM[1] + e[:, 2:3] * LUM[2]
        return torch.cat([inv, e / lum], 1)


class DepthNet(NormalsNet):
    """The learned relative depth, with the normals net's body and inputs.

    Input [N,4,H,W] as the normals net (sRGB, and the object's mask or
    zeros for a whole scene). Output [N,1,H,W]: disparity (larger = closer)
    up to an unknown positive scale and shift; the app normalises it to
    [0,1] per image (DESIGN §1). Trained with a scale- and shift-invariant
    loss, so only the shape of the disparity is learned, not its units.
    """

    def __init__(self, **kw):
        super().__init__(in_channels=4, out_channels=1, **kw)
        # Not zero: the loss divides by the prediction's spread.
        nn.init.normal_(self.head[-1].weight, std=1e-2)

    def forward(self, x):
        return self.features(x)


class LightNet(nn.Module):
    """The learned light direction of a background, with the normals net's encoder.

    Input [N,4,H,W] as the normals net for a whole scene (sRGB, mask plane
    zeros). The encoder and its global-context branch carry the normals
    net's names, so training starts from the shipped normals net's body
    (the geometry it knows). Then the bottleneck's mean and max over the
    image (where the shadows and lit faces are matters less than that they
    are there) go through a small MLP to the toward-light direction in
    camera space (x right, y up, z toward the viewer). Output [N,3], unit
    length. The last layer starts at zero with the bias of the app's neutral
    light (above-front), so an untrained net says what the classical prior
    says.
    """

    def __init__(self, widths=(24, 40, 64, 96, 144), hidden=128, in_channels=IN_CHANNELS):
        super().__init__()
        w = list(widths)
        self.in_channels, self.out_channels = in_channels, 3
        self.enc = nn.ModuleList([nn.Sequential(Down(in_channels, w[0]), conv(w[0], w[0]))])
        for i in range(1, LEVELS):
            self.enc.append(nn.Sequential(Down(w[i - 1], w[i]), conv(w[i], w[i])))
        self.mid = nn.Sequential(conv(w[-1], w[-1]), conv(w[-1], w[-1]))
        self.glob = nn.Sequential(nn.Conv2d(w[-1], w[-1], 1), nn.ReLU(inplace=True), nn.Conv2d(w[-1], w[-1], 1))
        self.head = nn.Sequential(nn.Linear(2 * w[-1], hidden), nn.ReLU(inplace=True), nn.Linear(hidden, 3))
        nn.init.zeros_(self.head[-1].weight)
        with torch.no_grad():
            self.head[-1].bias.copy_(torch.tensor([0.0, 0.5, 0.866]))

    def forward(self, x):
        h = x
        for e in self.enc:
            h = e(h)
        h = self.mid(h)
        h = h + self.glob(h.mean(dim=(2, 3), keepdim=True))
        pooled = torch.cat([h.mean(dim=(2, 3)), h.amax(dim=(2, 3))], 1)
        return F.normalize(self.head(pooled), dim=1)


class ShippedLight(nn.Module):
    """A LightNet as shipped: averaged with its mirror, never from below.

    Mirror: the net also sees the image mirrored left-right, that answer's x
    negated; both are summed and normalised. Where the image shows the
    light's side (shadows, lit faces) the two agree; where it does not they
    cancel toward x = 0, the frontal guess, rather than a coin toss.
    Floor: y (camera up) is raised to at least `min_y` and the vector
    renormalised. Held-out renders almost never get a y < 0 answer, but
    photos did (boxes, dim: lights from below the camera's horizon, which
    darkens objects' tops); lights there are rarer than those errors.
    Same contract as LightNet; the mirror doubles the work (6 ms more at
    192x128).
    """

    def __init__(self, net, mirror=True, min_y=None):
        super().__init__()
        self.net, self.mirror, self.min_y = net, mirror, min_y
        self.register_buffer("flip_x", torch.tensor([[-1.0, 1.0, 1.0]]))

    def forward(self, x):
        d = self.net(x)
        if self.mirror:
            d = d + self.net(torch.flip(x, dims=[3])) * self.flip_x
        d = F.normalize(d, dim=1)
        if self.min_y is not None:
            d = torch.cat([d[:, :1], d[:, 1:2].clamp(min=self.min_y), d[:, 2:]], 1)
            d = F.normalize(d, dim=1)
        return d
