#!/usr/bin/env python3
"""Exports a checkpoint to ONNX (opset 17) with H/W declared as "32*h"/"32*w".

tract's shape inference needs the expressions at the U-Net's skip
concatenations (../shared/TOOLCHAIN.md); ONNX Runtime ignores them. Verifies
the result with ONNX Runtime on 256x256 and 320x192 (W x H) inputs, checks the
output is in (0,1] and matches PyTorch, and times a 256x256 forward (2 threads).

Usage: export.py [--ckpt training/checkpoints/best.pt] [--out assets/models/reshade.onnx]
       export.py --random --out /tmp/x.onnx      (untrained net, for timing)
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np
import onnx
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from model import IN_CHANNELS, ReshadeNet, param_count  # noqa: E402


def load(ckpt):
    st = torch.load(ckpt, map_location="cpu", weights_only=False)
    net = ReshadeNet(**st.get("arch", {}))
    net.load_state_dict(st["model"])
    return net.eval(), st


def export_onnx(net, out, in_channels, output_name, producer, doc):
    """`net` to ONNX opset 17 at `out`: batch 1, H/W declared "32*h"/"32*w"
    (tract's shape inference needs them at the U-Net's skip concatenations)."""
    x = torch.rand(1, in_channels, 128, 160)
    tmp = out + ".tmp"
    torch.onnx.export(
        net, (x,), tmp, opset_version=17, input_names=["input"], output_names=[output_name],
        dynamic_axes={"input": {2: "H", 3: "W"}, output_name: {2: "H", 3: "W"}}, dynamo=False,
    )
    m = onnx.load(tmp)
    for v in list(m.graph.input) + list(m.graph.output):
        dims = v.type.tensor_type.shape.dim
        dims[0].ClearField("dim_param")
        dims[0].dim_value = 1
        dims[2].dim_param = "32*h"
        dims[3].dim_param = "32*w"
    m.producer_name = producer
    m.doc_string = doc
    onnx.checker.check_model(m)
    onnx.save(m, out)
    os.remove(tmp)


def ort_session(path, threads):
    """An ONNX Runtime CPU session with `threads` intra-op threads."""
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    return ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])


def forward_ms(sess, x, reps, warm=3):
    """Forward times of `x` in ms after `warm` passes, sorted."""
    for _ in range(warm):
        sess.run(None, {"input": x})
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        sess.run(None, {"input": x})
        ts.append(1000 * (time.perf_counter() - t))
    return sorted(ts)


def export(net, out):
    export_onnx(net, out, IN_CHANNELS, "inv_shading", "relight training/export.py",
                "relight re-shading net: input [1,10,H,W] (mask, A*S~ rgb, 1/(1+S~), (n+1)/2, depth, "
                "light_set: 1 = light set by the user, 0 = estimated), "
                "output [1,1,H,W] = 1/(1+S); H, W multiples of 32. MIT OR Apache-2.0.")


def verify(net, out, threads=2, reps=20):
    sess = ort_session(out, threads)
    res = {}
    for (w, h) in ((256, 256), (320, 192)):
        x = np.random.default_rng(0).random((1, IN_CHANNELS, h, w), dtype=np.float32)
        y = sess.run(None, {"input": x})[0]
        with torch.no_grad():
            yt = net(torch.from_numpy(x)).numpy()
        assert y.shape == (1, 1, h, w), y.shape
        assert np.all(y > 0) and np.all(y <= 1), (y.min(), y.max())
        res[f"{w}x{h}"] = {"max_abs_diff_vs_torch": float(np.abs(y - yt).max()), "min": float(y.min()),
                           "max": float(y.max())}
    x = np.random.default_rng(1).random((1, IN_CHANNELS, 256, 256), dtype=np.float32)
    ts = forward_ms(sess, x, reps)
    res["ort_256x256_ms_median"] = float(np.median(ts))
    res["ort_256x256_ms_min"] = float(np.min(ts))
    res["threads"] = threads
    res["onnx_bytes"] = os.path.getsize(out)
    res["params"] = param_count(net)
    return res


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ckpt", default=os.path.join(HERE, "checkpoints", "best.pt"))
    ap.add_argument("--out", default=os.path.join(os.path.dirname(HERE), "assets", "models", "reshade.onnx"))
    ap.add_argument("--random", action="store_true")
    ap.add_argument("--json", default=None, help="write the verification figures here")
    a = ap.parse_args()
    torch.set_num_threads(2)
    if a.random:
        net = ReshadeNet().eval()
        torch.manual_seed(0)
        for p in net.head[-1].parameters():
            torch.nn.init.normal_(p, std=0.1)
    else:
        net, _ = load(a.ckpt)
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    export(net, a.out)
    r = verify(net, a.out)
    print(json.dumps(r, indent=1))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(r, fh, indent=1)


if __name__ == "__main__":
    main()
