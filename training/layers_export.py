#!/usr/bin/env python3
"""Exports the normals network to ONNX (opset 17, H/W declared "32*h"/"32*w").

Verifies the file with ONNX Runtime against PyTorch on two sizes, and times
a 320x256 forward on 2 threads (the editor's scene analysis runs the net at
320 px on the long side).

Usage: layers_export.py [--ckpt training/checkpoints_layers/last.pt] [--out assets/models/normals.onnx]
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
from layers_model import IN_CHANNELS, NormalsNet  # noqa: E402
from export import export_onnx, forward_ms, ort_session  # noqa: E402
from model import param_count  # noqa: E402

DOC = ("relight normals net (training/layers_model.py): input [1,4,H,W] = sRGB r, g, b in [0,1] + mask "
       "(object's soft mask, or 0 for a whole scene); output [1,3,H,W] camera-space normals, x right, y up, "
       "z toward the viewer, signed (renormalise); H, W multiples of 32. MIT OR Apache-2.0.")


def load(ckpt):
    st = torch.load(ckpt, map_location="cpu", weights_only=False)
    net = NormalsNet(**st.get("arch", {}))
    net.load_state_dict(st["model"])
    return net.eval(), st


def export(net, out):
    export_onnx(net, out, IN_CHANNELS, "normals", "relight training/layers_export.py", DOC)


def verify(net, out, threads=2, reps=10):
    sess = ort_session(out, threads)
    res = {}
    for (w, h) in ((256, 256), (320, 192)):
        x = np.random.default_rng(0).random((1, IN_CHANNELS, h, w), dtype=np.float32)
        y = sess.run(None, {"input": x})[0]
        with torch.no_grad():
            yt = net(torch.from_numpy(x)).numpy()
        assert y.shape == (1, 3, h, w), y.shape
        assert np.all(np.isfinite(y))
        res[f"{w}x{h}"] = {"max_abs_diff_vs_torch": float(np.abs(y - yt).max())}
    x = np.random.default_rng(1).random((1, IN_CHANNELS, 256, 320), dtype=np.float32)
    res["ort_320x256_ms_median"] = float(np.median(forward_ms(sess, x, reps, warm=2)))
    res["threads"] = threads
    res["onnx_bytes"] = os.path.getsize(out)
    res["params"] = param_count(net)
    return res


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ckpt", default=os.path.join(HERE, "checkpoints_layers", "last.pt"))
    ap.add_argument("--out", default=os.path.join(os.path.dirname(HERE), "assets", "models", "normals.onnx"))
    ap.add_argument("--random", action="store_true")
    ap.add_argument("--json", default=None, help="write the verification figures here")
    a = ap.parse_args()
    torch.set_num_threads(2)
    if a.random:
        net = NormalsNet().eval()
        torch.manual_seed(0)
        for p in net.head[-1].parameters():
            torch.nn.init.normal_(p, std=0.1)
    else:
        net, st = load(a.ckpt)
        print(f"checkpoint step {st['step']}, {st.get('scenes')} scenes", file=sys.stderr)
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    export(net, a.out)
    r = verify(net, a.out)
    print(json.dumps(r, indent=1))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(r, fh, indent=1)


if __name__ == "__main__":
    main()
