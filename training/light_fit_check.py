#!/usr/bin/env python3
"""Which layer misleads the background light fit? A held-out diagnostic.

For each of the re-shader's held-out renders of a split (training/data/render,
"select" ids % 20 == 9, "test" ids % 20 == 19), `relight harmonize --layers`
with the network's normals for the scene too (`--model normals=<file>`) gives
the app's background layers: shading (classical Retinex) and normals. The
light fit of DESIGN §1 (least squares of shading against n.l + c, l_z >= 0,
c >= 0, the app's tiny Tikhonov pull toward a neutral light) is then redone
here on four combinations, each layer either the app's or the render's truth
(the true shading of the scene outside the object, its true normals), and
the median angle to the true light direction is printed.

With true normals and true shading the fit is still far off on these scenes
(a floor and a back wall span no horizontal normal, so l_x is unobservable,
and soft lights, interreflection and max(n.l, 0) break the linear model):
the light-direction target of issue #11 (median <= 25 deg) is out of reach
of this fit on this data whatever the layers.

Usage: light_fit_check.py [--split select|test] [--model assets/models/normals.onnx]
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import subprocess
import sys
import tempfile

import numpy as np
from PIL import Image

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from prepare import read_exr, read_png, relight_bin  # noqa: E402


def solve_bounded(m, b):
    """min th'M th - 2 b'th subject to th[2] >= 0 (l_z), th[3] >= 0 (c): every active set."""
    best = None
    for act in itertools.product([False, True], repeat=2):
        free = [0, 1] + ([] if act[0] else [2]) + ([] if act[1] else [3])
        th = np.zeros(4)
        th[free] = np.linalg.solve(m[np.ix_(free, free)], b[free])
        if th[2] < -1e-9 or th[3] < -1e-9:
            continue
        cost = th @ m @ th - 2 * b @ th
        if best is None or cost < best[0]:
            best = (cost, th)
    return best[1]


def fit(shading, normals, weight):
    """The app's fit (src/light.rs::fit_light): LS + a 1e-5 Tikhonov pull to a neutral light."""
    x = np.concatenate([normals, np.ones(normals.shape[:-1] + (1,))], -1).reshape(-1, 4)
    s, w = shading.reshape(-1), weight.reshape(-1)
    m = (x * w[:, None]).T @ x
    b = (x * w[:, None]).T @ s
    mean_s = b[3] / max(w.sum(), 1e-12)
    prior = np.array([0.0, 0.6 * mean_s * 0.5, 0.6 * mean_s * 0.866, 0.4 * mean_s])
    lam = 1e-5 * np.trace(m) / 4 + 1e-12
    return solve_bounded(m + lam * np.eye(4), b + lam * prior)


def resize(a, w, h):
    return np.asarray(Image.fromarray(a.astype(np.float32), mode="F").resize((w, h), Image.BILINEAR))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=os.path.join(HERE, "data", "render"))
    ap.add_argument("--split", default="select", choices=["select", "test"])
    ap.add_argument("--model", default=os.path.join(os.path.dirname(HERE), "assets", "models", "normals.onnx"))
    a = ap.parse_args()
    bin_ = relight_bin()
    rem = 9 if a.split == "select" else 19
    combos = ["app normals + app shading", "true normals + app shading", "app normals + true shading",
              "true normals + true shading"]
    errs = {c: [] for c in combos}
    for sid in range(rem, 300, 20):
        d = os.path.join(a.data, f"s{sid:05d}")
        if not os.path.exists(os.path.join(d, "meta.json")):
            continue
        with tempfile.TemporaryDirectory() as tmp:
            lay = os.path.join(tmp, "layers")
            r = subprocess.run([bin_, "--model", f"normals={a.model}", "harmonize", "--bg", os.path.join(d, "bg.png"),
                                "--composite", os.path.join(d, "comp_a.png"), "--mask", os.path.join(d, "mask.png"),
                                "--out", os.path.join(tmp, "o.png"), "--layers", lay, "--shadow", "off",
                                "--reshade", "none"], capture_output=True, text=True)
            if r.returncode != 0:
                print(f"s{sid:05d}: relight failed: {r.stderr.strip()[-300:]}", file=sys.stderr)
                continue
            s_app = read_exr(os.path.join(lay, "bg_shading.exr"))
            s_app = s_app[..., 0] if s_app.ndim == 3 else s_app
            h, w = s_app.shape
            n_app = read_png(os.path.join(lay, "bg_normals.png"))[..., :3].astype(np.float64) * 2 - 1
            valid = read_png(os.path.join(lay, "bg_valid.png")).astype(np.float64)
            valid = valid[..., 0] if valid.ndim == 3 else valid
        z = np.load(os.path.join(d, "truth.npz"))
        obj = z["mask"] > 0
        n_true = np.stack([resize(z["N"][..., c].astype(np.float32), w, h) for c in range(3)], -1)
        s_true = resize(np.where(obj, 0, z["S_a"]), w, h)
        ok_true = resize((~obj & z["valid_a"]).astype(np.float32), w, h) > 0.999
        truth = np.array(json.load(open(os.path.join(d, "meta.json")))["light_a"]["direction_cam"])
        truth /= np.linalg.norm(truth)
        for c in combos:
            n = n_true if c.startswith("true normals") else n_app
            n = n / (np.linalg.norm(n, axis=-1, keepdims=True) + 1e-9)
            true_s = c.endswith("true shading")
            th = fit(s_true if true_s else s_app, n, valid * ok_true if true_s else valid)
            dirn = th[:3] / (np.linalg.norm(th[:3]) + 1e-12)
            errs[c].append(float(np.degrees(np.arccos(np.clip(dirn @ truth, -1, 1)))))
    for c in combos:
        print(f"{c:30s} light direction error: median {np.median(errs[c]):5.1f} deg, mean {np.mean(errs[c]):5.1f} "
              f"({len(errs[c])} scenes)")


if __name__ == "__main__":
    main()
