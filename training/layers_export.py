#!/usr/bin/env python3
"""Exports the learned-layers networks to ONNX (opset 17, H/W declared "32*h"/"32*w").

`--net normals` (default): the normals net, assets/models/normals.onnx;
`--net intrinsic`: the intrinsic net (albedo + RGB shading), assets/models/intrinsic.onnx;
`--net depth`: the depth net (relative disparity), assets/models/depth.onnx.
Verifies the file with ONNX Runtime against PyTorch on two sizes, and times
a 320x256 forward on 2 threads (the editor's scene analysis runs the nets at
256-320 px on the long side).

Usage: layers_export.py [--net normals|intrinsic|depth] [--ckpt CKPT] [--out F.onnx] [--json F]
       layers_export.py --random --out /tmp/n.onnx    (untrained net, for wiring tests)
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from layers_model import DepthNet, IntrinsicNet, NormalsNet  # noqa: E402
from export import export_onnx, forward_ms, ort_session  # noqa: E402
from model import param_count  # noqa: E402

NETS = {
    "normals": {
        "cls": NormalsNet, "output": "normals", "ckpt": "checkpoints_layers", "file": "normals.onnx",
        "doc": ("relight normals net (training/layers_model.py): input [1,4,H,W] = sRGB r, g, b in [0,1] + mask "
                "(object's soft mask, or 0 for a whole scene); output [1,3,H,W] camera-space normals, x right, "
                "y up, z toward the viewer, signed (renormalise); H, W multiples of 32. MIT OR Apache-2.0."),
    },
    "intrinsic": {
        "cls": IntrinsicNet, "output": "shading", "ckpt": "checkpoints_intrinsic", "file": "intrinsic.onnx",
        "doc": ("relight intrinsic net (training/layers_model.py): input [1,3,H,W] = sRGB r, g, b in [0,1]; "
                "output [1,4,H,W] = inverse shading luminance 1/(1+L), then the shading's colour (linear RGB, "
                "unit luminance): RGB shading = L * colour, albedo = image / RGB shading; H, W multiples of 32. "
                "MIT OR Apache-2.0."),
    },
    "depth": {
        "cls": DepthNet, "output": "disparity", "ckpt": "checkpoints_depth", "file": "depth.onnx",
        "doc": ("relight depth net (training/layers_model.py): input [1,4,H,W] = sRGB r, g, b in [0,1] + mask "
                "(object's soft mask, or 0 for a whole scene); output [1,1,H,W] relative disparity, larger = "
                "closer, up to an unknown positive scale and shift (normalise per image); H, W multiples of 32. "
                "MIT OR Apache-2.0."),
    },
}


def load(cls, ckpt):
    st = torch.load(ckpt, map_location="cpu", weights_only=False)
    net = cls(**st.get("arch", {}))
    net.load_state_dict(st["model"])
    return net.eval(), st


def export(net, out, spec):
    export_onnx(net, out, net.in_channels, spec["output"], "relight training/layers_export.py", spec["doc"])


def verify(net, out, threads=2, reps=10):
    sess = ort_session(out, threads)
    res = {}
    cin, cout = net.in_channels, net.out_channels
    for (w, h) in ((256, 256), (320, 192)):
        x = np.random.default_rng(0).random((1, cin, h, w), dtype=np.float32)
        y = sess.run(None, {"input": x})[0]
        with torch.no_grad():
            yt = net(torch.from_numpy(x)).numpy()
        assert y.shape == (1, cout, h, w), y.shape
        assert np.all(np.isfinite(y))
        res[f"{w}x{h}"] = {"max_abs_diff_vs_torch": float(np.abs(y - yt).max())}
    x = np.random.default_rng(1).random((1, cin, 256, 320), dtype=np.float32)
    res["ort_320x256_ms_median"] = float(np.median(forward_ms(sess, x, reps, warm=2)))
    res["threads"] = threads
    res["onnx_bytes"] = os.path.getsize(out)
    res["params"] = param_count(net)
    return res


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--net", default="normals", choices=sorted(NETS))
    ap.add_argument("--ckpt", default=None)
    ap.add_argument("--out", default=None)
    ap.add_argument("--random", action="store_true")
    ap.add_argument("--json", default=None, help="write the verification figures here")
    a = ap.parse_args()
    spec = NETS[a.net]
    ckpt = a.ckpt or os.path.join(HERE, spec["ckpt"], "last.pt")
    out = a.out or os.path.join(os.path.dirname(HERE), "assets", "models", spec["file"])
    torch.set_num_threads(2)
    if a.random:
        net = spec["cls"]().eval()
        torch.manual_seed(0)
        for p in net.head[-1].parameters():
            torch.nn.init.normal_(p, std=0.1)
    else:
        net, st = load(spec["cls"], ckpt)
        print(f"checkpoint step {st['step']}, {st.get('scenes')} scenes", file=sys.stderr)
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    export(net, out, spec)
    r = verify(net, out)
    print(json.dumps(r, indent=1))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(r, fh, indent=1)


if __name__ == "__main__":
    main()
