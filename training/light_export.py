#!/usr/bin/env python3
"""Exports the light-direction network (layers_model.LightNet) to ONNX.

Opset 17, input [1,4,H,W] with H/W declared "32*h"/"32*w" (any multiple of
32), output [1,3]. Verifies the file with ONNX Runtime against PyTorch on
three sizes and times the app's 192x128 forward on 2 threads.

Usage: light_export.py [--ckpt training/checkpoints_light/last.pt] [--out assets/models/light.onnx] [--mirror]
                       [--min-y Y] [--json F]
       light_export.py --random --out /tmp/l.onnx    (untrained net, for wiring tests)
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np
import onnx
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from export import forward_ms, ort_session  # noqa: E402
from layers_model import LightNet, ShippedLight  # noqa: E402
from model import param_count  # noqa: E402

DOC = ("relight light net (training/layers_model.py LightNet): input [1,4,H,W] = a background's sRGB r, g, b in "
       "[0,1] + a plane of zeros; output [1,3] = the direction toward the light in camera space (x right, y up, "
       "z toward the viewer), unit length; H, W multiples of 32. MIT OR Apache-2.0.")


def export(net, out):
    x = torch.rand(1, 4, 128, 192)
    tmp = out + ".tmp"
    torch.onnx.export(net, (x,), tmp, opset_version=17, input_names=["input"], output_names=["direction"],
                      dynamic_axes={"input": {2: "H", 3: "W"}}, dynamo=False)
    m = onnx.load(tmp)
    dims = m.graph.input[0].type.tensor_type.shape.dim
    dims[2].dim_param = "32*h"
    dims[3].dim_param = "32*w"
    m.producer_name = "relight training/light_export.py"
    m.doc_string = DOC
    onnx.checker.check_model(m)
    onnx.save(m, out)
    os.remove(tmp)


def verify(net, out, threads=2, reps=20):
    sess = ort_session(out, threads)
    res = {}
    for (w, h) in ((192, 128), (128, 192), (224, 160)):
        x = np.random.default_rng(0).random((1, 4, h, w), dtype=np.float32)
        x[:, 3] = 0
        y = sess.run(None, {"input": x})[0]
        with torch.no_grad():
            yt = net(torch.from_numpy(x)).numpy()
        assert y.shape == (1, 3), y.shape
        assert np.all(np.isfinite(y))
        res[f"{w}x{h}"] = {"max_abs_diff_vs_torch": float(np.abs(y - yt).max())}
    x = np.random.default_rng(1).random((1, 4, 128, 192), dtype=np.float32)
    res["ort_192x128_ms_median"] = float(np.median(forward_ms(sess, x, reps, warm=3)))
    res["threads"] = threads
    res["onnx_bytes"] = os.path.getsize(out)
    res["params"] = param_count(net)
    return res


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ckpt", default=os.path.join(HERE, "checkpoints_light", "last.pt"))
    ap.add_argument("--out", default=os.path.join(os.path.dirname(HERE), "assets", "models", "light.onnx"))
    ap.add_argument("--random", action="store_true")
    ap.add_argument("--json", default=None)
    ap.add_argument("--mirror", action="store_true", help="average with the mirrored image (ShippedLight)")
    ap.add_argument("--min-y", type=float, default=None, help="raise the direction's y to at least this (ShippedLight)")
    a = ap.parse_args()
    torch.set_num_threads(2)
    net = LightNet()
    if a.random:
        torch.manual_seed(0)
        torch.nn.init.normal_(net.head[-1].weight, std=0.1)
    else:
        st = torch.load(a.ckpt, map_location="cpu", weights_only=False)
        net.load_state_dict(st["model"])
        print(f"checkpoint step {st['step']}, {st.get('scenes')} scenes", file=sys.stderr)
    if a.mirror or a.min_y is not None:
        net = ShippedLight(net, a.mirror, a.min_y)
    net.eval()
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    export(net, a.out)
    r = verify(net, a.out)
    print(json.dumps(r, indent=1))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(r, fh, indent=1)


if __name__ == "__main__":
    main()
