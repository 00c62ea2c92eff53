#!/usr/bin/env python3
"""Held-out check of the object's cast + contact shadow against path-traced truth.

For every rendered held-out scene (id % 10 == 9; "select" id % 20 == 9 for
choices, "test" id % 20 == 19 read once), the naive composite is the object's
pixels of `comp_a` (object rendered under light A, with its true shadow) pasted
onto `bg` (the same scene without the object, light A) through its coverage
mask. `relight harmonize` runs on it with the *true* light A typed in
(`--light/--strength/--ambient`, only the ambient/strength ratio matters for
the shadow), `--reshade none`, once with `--shadow off` and once with
`--shadow on`. The error is measured in a band around the object outside its
mask (0 < distance <= 0.6 x the object's height, pixels fully covered by
geometry) against `comp_a`: RMSE of the sRGB values and of log luminance.

    training/.venv/bin/python training/shadow_eval.py [--split select|test|all]
        [--opacity O --softness S] [--json training/shadow_eval_results.json]

Needs the renders (training/render/render.py --start 9 --count 30 --stride 10)
and a relight binary ($RELIGHT_BIN, else target/release/relight, else target/debug/relight).
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

import numpy as np
from PIL import Image

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from prepare import linear_to_srgb, relight_bin, srgb_to_linear  # noqa: E402


def load(path):
    return np.asarray(Image.open(path).convert("RGB"), dtype=np.float64) / 255.0


def dilate(m, r):
    out = m.copy()
    for _ in range(r):
        p = np.pad(out, 1)
        out = np.maximum.reduce([p[1:-1, 1:-1], p[:-2, 1:-1], p[2:, 1:-1], p[1:-1, :-2], p[1:-1, 2:]])
    return out


def scene_ids(split):
    ids = range(9, 10000, 10)
    if split == "select":
        return [i for i in ids if i % 20 == 9]
    if split == "test":
        return [i for i in ids if i % 20 == 19]
    return list(ids)


def run(bin_, d, tmp, light, shadow, opacity, softness):
    out = os.path.join(tmp, f"out_{shadow}.png")
    cmd = [bin_, "harmonize", "--bg", os.path.join(d, "bg.png"), "--composite", os.path.join(tmp, "naive.png"),
           "--mask", os.path.join(d, "mask.png"), "--out", out, "--reshade", "none", "--no-albedo",
           "--light", ",".join(f"{v:.6f}" for v in light["direction_cam"]),
           "--strength", f"{light['strength']:.6f}", "--ambient", f"{light['ambient']:.6f}",
           "--shadow", shadow, "--shadow-opacity", str(opacity), "--shadow-softness", str(softness)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(r.stderr.strip())
    return load(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=os.path.join(HERE, "data", "render"))
    ap.add_argument("--split", default="select", choices=["select", "test", "all"])
    ap.add_argument("--opacity", type=float, default=0.7)
    ap.add_argument("--softness", type=float, default=1.0)
    ap.add_argument("--json")
    ap.add_argument("--strips", help="write <id>.png strips (shadow off | on | truth) into this folder")
    a = ap.parse_args()
    bin_ = relight_bin()
    rows = []
    for sid in scene_ids(a.split):
        d = os.path.join(a.data, f"s{sid:05d}")
        if not os.path.exists(os.path.join(d, "meta.json")):
            continue
        meta = json.load(open(os.path.join(d, "meta.json")))
        truth = load(os.path.join(d, "comp_a.png"))
        bg = load(os.path.join(d, "bg.png"))
        mask = np.asarray(Image.open(os.path.join(d, "mask.png")).convert("L"), dtype=np.float64) / 255.0
        cover = np.load(os.path.join(d, "truth.npz"))["cover"]
        ys, _ = np.nonzero(mask > 0.5)
        if len(ys) < 20:
            continue
        h = ys.max() - ys.min() + 1
        inside = (mask > 0.0).astype(np.float64)
        band = (dilate(inside, max(2, int(0.6 * h))) > 0) & (inside == 0) & (cover > 0.999)
        a_ = mask[..., None]
        naive = linear_to_srgb(a_ * srgb_to_linear(truth) + (1 - a_) * srgb_to_linear(bg))
        with tempfile.TemporaryDirectory() as tmp:
            Image.fromarray((naive * 255 + 0.5).astype(np.uint8)).save(os.path.join(tmp, "naive.png"))
            try:
                off = run(bin_, d, tmp, meta["light_a"], "off", a.opacity, a.softness)
                on = run(bin_, d, tmp, meta["light_a"], "on", a.opacity, a.softness)
            except RuntimeError as e:
                print(f"s{sid:05d}: relight failed: {e}", file=sys.stderr)
                continue
        lum = lambda im: np.log(srgb_to_linear(im) @ [0.2126, 0.7152, 0.0722] + 1e-3)
        def err(im):
            diff = (im - truth)[band]
            dl = (lum(im) - lum(truth))[band]
            return float(np.sqrt((diff ** 2).mean())), float(np.sqrt((dl ** 2).mean()))
        (e_off, l_off), (e_on, l_on) = err(off), err(on)
        if a.strips:
            os.makedirs(a.strips, exist_ok=True)
            strip = np.concatenate([off, on, truth], axis=1)
            Image.fromarray((np.clip(strip, 0, 1) * 255 + 0.5).astype(np.uint8)).save(
                os.path.join(a.strips, f"s{sid:05d}.png"))
        rows.append({"id": sid, "kind": meta["kind"], "band_px": int(band.sum()),
                     "rmse_off": e_off, "rmse_on": e_on, "logl_off": l_off, "logl_on": l_on})
        print(f"s{sid:05d} {meta['kind']:8s} band {band.sum():6d}  rmse {e_off:.4f} -> {e_on:.4f}  "
              f"log-lum {l_off:.4f} -> {l_on:.4f}", flush=True)
    if not rows:
        sys.exit("no scenes evaluated")
    mean = lambda k: float(np.mean([r[k] for r in rows]))
    summary = {
        "split": a.split, "scenes": len(rows), "opacity": a.opacity, "softness": a.softness,
        "rmse_off": mean("rmse_off"), "rmse_on": mean("rmse_on"),
        "logl_off": mean("logl_off"), "logl_on": mean("logl_on"),
        "improved": sum(r["rmse_on"] < r["rmse_off"] for r in rows),
    }
    print(json.dumps(summary, indent=1))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump({"summary": summary, "scenes": rows}, fh, indent=1)


if __name__ == "__main__":
    main()
