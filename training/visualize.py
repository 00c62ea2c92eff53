#!/usr/bin/env python3
"""Contact sheet of held-out samples: per row, the mask, the Lambertian input
shading, the network's shading, the true shading, then the same three as images
A * S (the app's albedo), all inside the working crop (sRGB, shading / 2).

Usage: visualize.py [--model assets/models/reshade.onnx] [--n 8] [--out sheet.png]
"""

from __future__ import annotations

import argparse
import glob
import os

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default=os.path.join(os.path.dirname(HERE), "assets", "models", "reshade.onnx"))
    ap.add_argument("--data", default=os.path.join(HERE, "data", "samples", "val"))
    ap.add_argument("--n", type=int, default=8)
    ap.add_argument("--out", default=os.path.join(HERE, "data", "val_sheet.png"))
    a = ap.parse_args()
    import mitsuba as mi
    import onnxruntime as ort

    from eval import decode, run

    mi.set_variant("scalar_rgb")
    sess = ort.InferenceSession(a.model, providers=["CPUExecutionProvider"])
    files = sorted(glob.glob(os.path.join(a.data, "*.npz")))
    step = max(1, len(files) // a.n)
    rows, W, H = [], 256, 256
    for f in files[::step][: a.n]:
        z = np.load(f)
        x, t, alb = z["input"], z["target"], z["albedo"]
        sl, sn, st = decode(x[4]), decode(run(sess, x)[0]), decode(t[0])
        tiles = [np.repeat(x[0][..., None], 3, -1)]
        tiles += [np.repeat((s / 2)[..., None], 3, -1) for s in (sl, sn, st)]
        tiles += [(alb * s[None]).transpose(1, 2, 0) for s in (sl, sn, st)]
        pad = [np.pad(q[:H, :W], ((0, H - min(H, q.shape[0])), (0, W - min(W, q.shape[1])), (0, 0)))
               for q in tiles]
        rows.append(np.concatenate(pad, 1))
    sheet = np.clip(np.concatenate(rows, 0), 0, 1).astype(np.float32)
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    mi.Bitmap(sheet).convert(mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.UInt8, True).write(a.out)
    print(a.out)


if __name__ == "__main__":
    main()
