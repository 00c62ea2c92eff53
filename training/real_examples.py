#!/usr/bin/env python3
"""Looks at the model on the shared real composites (../shared/examples/composites):
for each, `relight harmonize --layers` (estimated light, no albedo edit), then the
ONNX model on the layers' nine channels, and a strip: the composite crop, the
Lambertian-only result A * S~, the re-shaded result A * S_net, and the two
shadings (/2). A ten-input model (+ light_set) runs as the app runs it on
an estimated light (light_set 0), and once more as if the user had set that
same light (light_set 1: what the editor shows after the first touch of a
light control); its result and shading are two more tiles. Written to training/data/real/<name>.png (not committed: the
photos are not the project's).

Usage: real_examples.py [--model assets/models/reshade.onnx] [--max-size 384]
"""

from __future__ import annotations

import argparse
import glob
import os
import shutil
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import prepare as P  # noqa: E402
from eval import decode, run  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default=os.path.join(os.path.dirname(HERE), "assets", "models", "reshade.onnx"))
    ap.add_argument("--examples", default=os.path.join(os.path.dirname(HERE), "..", "shared", "examples", "composites"))
    ap.add_argument("--out", default=os.path.join(HERE, "data", "real"))
    ap.add_argument("--max-size", type=int, default=384)
    a = ap.parse_args()
    import onnxruntime as ort

    if not os.path.isdir(a.examples):
        sys.exit(f"no examples at {a.examples}")
    sess = ort.InferenceSession(a.model, providers=["CPUExecutionProvider"])
    binary = P.relight_bin()
    os.makedirs(a.out, exist_ok=True)
    m = P.mi()
    for d in sorted(glob.glob(os.path.join(a.examples, "*"))):
        name = os.path.basename(d)
        bg = glob.glob(os.path.join(d, "bg.*"))[0]
        layers = os.path.join(a.out, name + "_layers")
        shutil.rmtree(layers, ignore_errors=True)
        cmd_extra = ["--max-size", str(a.max_size)]
        import subprocess

        r = subprocess.run([binary, "harmonize", "--bg", bg, "--composite", os.path.join(d, "composite.png"),
                            "--mask", os.path.join(d, "mask.png"), "--out", layers + "_out.png", "--layers", layers,
                            "--no-albedo"] + cmd_extra, capture_output=True, text=True)
        if r.returncode:
            print(name, "failed:", r.stderr.strip())
            continue
        x, _ = P.reshade_input(layers)
        alb = P.read_exr(os.path.join(layers, "albedo.exr"))[..., :3]
        img = alb * P.read_exr(os.path.join(layers, "shading.exr"))[..., :1]
        ten = sess.get_inputs()[0].shape[1] == 10
        flagged = (lambda f: np.concatenate([x, np.full_like(x[:1], f)])) if ten else (lambda f: x)
        sl, sn = decode(x[4]), decode(run(sess, flagged(0.0))[0])
        mask = x[0][..., None]
        tiles = [img, alb * sl[..., None] * mask + img * (1 - mask), alb * sn[..., None] * mask + img * (1 - mask),
                 np.repeat(sl[..., None] / 2, 3, -1), np.repeat(sn[..., None] / 2, 3, -1)]
        extra = ""
        if ten:
            ss = decode(run(sess, flagged(1.0))[0])
            tiles += [alb * ss[..., None] * mask + img * (1 - mask), np.repeat(ss[..., None] / 2, 3, -1)]
            extra = f", with light_set 1: mean S_net {ss[x[0] > 0.5].mean():.3f}"
        strip = np.clip(np.concatenate(tiles, 1), 0, 1).astype(np.float32)
        out = os.path.join(a.out, name + ".png")
        m.Bitmap(strip).convert(m.Bitmap.PixelFormat.RGB, m.Struct.Type.UInt8, True).write(out)
        inside = x[0] > 0.5
        print(f"{name}: {out}  mean S~ in mask {sl[inside].mean():.3f}, mean S_net {sn[inside].mean():.3f}, "
              f"mean |S_net - S~| {np.abs(sn - sl)[inside].mean():.3f}{extra}")


if __name__ == "__main__":
    main()
