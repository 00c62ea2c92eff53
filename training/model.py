"""The re-shading network: a compact U-Net that refines the Lambertian shading.

Input [N,10,H,W]: the app's nine channels (`reshade_input.npy`, src/reshade.rs)
plus `light_set`, a constant plane: 1 when the light was set by the user (its
strength and ambient are what the user wants: keep the level), 0 when the app
estimated it from the background (its level may be wrong: correct it from the
scene). Without it the two cases look alike to the net and it learnt a
compromise that served neither (see training/README.md). Output
[N,1,H,W] inverse shading 1/(1+S) in (0,1). H, W multiples of 32 (five 2x
downsamplings: 1/2 ... 1/32). The net predicts a residual in logit space on top
of the input inverse Lambertian shading (channel 4): its last layer starts at
zero, so an untrained net returns the Lambertian shading exactly, and training
only has to learn the corrections (cast/attached shadows, occlusion,
interreflection, light-model errors).

Cost is kept off full resolution (the only full-resolution layers are the
head, which sees the upsampled features and the raw input channels), so a
256x256 forward is about 1.2 GFLOP.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

LEVELS = 5  # 2^5 = 32: inputs must be multiples of 32
IN_CHANNELS = 10  # the app's nine + light_set


def conv(ci, co):
    return nn.Sequential(nn.Conv2d(ci, co, 3, padding=1), nn.ReLU(inplace=True))


class Down(nn.Module):
    """3x3 stride-2 convolution on an input edge-padded by one pixel at the
    bottom/right only. Same cost and receptive field as `padding=1`, but the
    output size is (H+1-3)/2+1 = H/2 exactly, an expression tract's symbolic
    shape inference simplifies; with `padding=1` it is floor((H-1)/2)+1, which
    tract cannot prove equal to H/2 and then refuses the skip concatenation."""

    def __init__(self, ci, co):
        super().__init__()
        self.conv = nn.Conv2d(ci, co, 3, stride=2, padding=0)

    def forward(self, x):
        return F.relu(self.conv(F.pad(x, (0, 1, 0, 1), mode="replicate")))


class ReshadeNet(nn.Module):
    def __init__(self, widths=(16, 32, 48, 96, 128), dec=(96, 48, 32, 16), head=8):
        super().__init__()
        w = list(widths)
        # level 0 = 1/2 resolution ... level 4 = 1/32
        self.enc = nn.ModuleList([nn.Sequential(Down(IN_CHANNELS, w[0]), conv(w[0], w[0]))])
        for i in range(1, LEVELS):
            self.enc.append(nn.Sequential(Down(w[i - 1], w[i]), conv(w[i], w[i])))
        self.mid = conv(w[-1], w[-1])
        # Global context: the bottleneck's spatial mean, fed back to every
        # position, and a per-image shading gain (a constant added to the
        # logit residual multiplies S, since logit(1/(1+S)) = -log S). The
        # Lambertian input's overall level is what is most often wrong (the
        # light fit's strength and ambient against the object's true
        # shading), and a global gain is hard for local convolutions alone.
        self.glob = nn.Sequential(nn.Conv2d(w[-1], w[-1], 1), nn.ReLU(inplace=True), nn.Conv2d(w[-1], w[-1], 1))
        self.gain = nn.Conv2d(w[-1], 1, 1)
        nn.init.zeros_(self.gain.weight)
        nn.init.zeros_(self.gain.bias)
        self.dec = nn.ModuleList()
        prev = w[-1]
        for i in range(LEVELS - 1):
            skip = w[LEVELS - 2 - i]
            self.dec.append(conv(prev + skip, dec[i]))
            prev = dec[i]
        self.head = nn.Sequential(conv(prev + IN_CHANNELS, head), nn.Conv2d(head, 1, 1))
        nn.init.zeros_(self.head[-1].weight)
        nn.init.zeros_(self.head[-1].bias)

    def forward(self, x):
        inv = x[:, 4:5].clamp(1e-3, 1 - 1e-3)
        logit = torch.log(inv) - torch.log(1 - inv)
        skips = []
        h = x
        for e in self.enc:
            h = e(h)
            skips.append(h)
        h = self.mid(skips.pop())
        g = h.mean(dim=(2, 3), keepdim=True)
        h = h + self.glob(g)
        gain = self.gain(g)
        for d in self.dec:
            h = F.interpolate(h, scale_factor=2.0, mode="nearest")
            h = d(torch.cat([h, skips.pop()], 1))
        h = F.interpolate(h, scale_factor=2.0, mode="nearest")
        r = self.head(torch.cat([h, x], 1))
        return torch.sigmoid(logit + r + gain)


def with_light_set(x, light_set):
    """Appends the constant `light_set` plane to nine-channel input(s) [.., 9, H, W]."""
    flag = np.full(x.shape[:-3] + (1,) + x.shape[-2:], float(light_set), dtype=x.dtype)
    return np.concatenate([x, flag], axis=-3)


def light_set_of(variant):
    """Training sample variant -> light_set: only b (the user edited the light) is 1."""
    return 1.0 if str(variant) == "b" else 0.0


def widen_inputs(state, old=9):
    """A nine-input checkpoint's weights for IN_CHANNELS inputs: zero weights on
    the new channels, so the widened net computes exactly what the old one did."""
    state = dict(state)
    for k in ("enc.0.0.conv.weight", "head.0.0.weight"):
        w = state[k]
        extra = torch.zeros(w.shape[0], IN_CHANNELS - old, *w.shape[2:], dtype=w.dtype)
        state[k] = torch.cat([w, extra], 1)
    return state


def param_count(m):
    return sum(p.numel() for p in m.parameters())


def init_from_onnx(net, path):
    """Copies every weight of an exported net whose name and shape match (the body)."""
    import onnx
    from onnx import numpy_helper

    own = net.state_dict()
    got = 0
    for init in onnx.load(path).graph.initializer:
        if init.name in own and tuple(own[init.name].shape) == tuple(init.dims):
            own[init.name] = torch.from_numpy(numpy_helper.to_array(init).copy())
            got += 1
    net.load_state_dict(own)
    return got
