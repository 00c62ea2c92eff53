#!/usr/bin/env python3
"""Side by side on the shared photographs (../shared/examples): classical | previous | learned.

No ground truth: these are strips to look at, and the fitted light of each.
Three rows per photo, through the app itself: "classical" (`--model
normals=classical --model intrinsic=classical --model depth=classical`),
"previous" (the previous default: learned normals and intrinsic net, depth
integrated from the normals, `--model depth=classical`) and "learned"
(today's default, with the learned depth net):

  composites/<name>   `relight harmonize --layers`: the result, the object's
                      albedo, normals, depth and refined shading, the background's normals;
  backgrounds/<name>  the background's albedo, normals, shading and fitted light
                      (a small object pasted in, `relight compose --layers`);
  foregrounds/<name>  the result, the object's albedo, normals, depth and refined
                      shading, pasted onto the classroom photo.

Strips go to training/data/photos/ (not committed: the photos are not the
project's), a summary of the fitted lights to stdout and --json.

Usage: layers_photos.py [--examples ../shared/examples] [--out training/data/photos] [--json F]
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import subprocess
import sys

import numpy as np
from PIL import Image

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from prepare import relight_bin  # noqa: E402

ESTIMATORS = ("classical", "previous", "learned")


def run(cmd):
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: {r.stderr.strip()[-400:]}")


def tile(path, h):
    im = Image.open(path)
    if im.mode in ("I;16", "I;16B", "I"):  # 16-bit grey (shading layers): scale, don't clip
        a = np.asarray(im, dtype=np.float64)
        a = a / max(np.percentile(a, 99.5), 1.0)
        im = Image.fromarray((np.clip(a, 0, 1) * 255 + 0.5).astype(np.uint8))
    im = im.convert("RGB")
    return np.asarray(im.resize((max(1, round(im.width * h / im.height)), h), Image.BILINEAR))


def strip(tiles, h):
    gap = np.full((h, 4, 3), 255, np.uint8)
    out = []
    for t in tiles:
        out += [t, gap]
    return np.concatenate(out[:-1], 1)


def result_crop(out, layers):
    """Writes the object's region of the output `out` (layers.json's crop) as layers/result_crop.png."""
    c = json.load(open(os.path.join(layers, "layers.json")))["crop"]
    crop = Image.open(out).convert("RGB").crop((c["x"], c["y"], c["x"] + c["width"], c["y"] + c["height"]))
    crop.save(os.path.join(layers, "result_crop.png"))


def model_flag(est):
    return {"classical": ["--model", "normals=classical", "--model", "intrinsic=classical", "--model",
                          "depth=classical"],
            "previous": ["--model", "depth=classical"], "learned": []}[est]


def light_of(layers):
    return json.load(open(os.path.join(layers, "light.json")))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--examples", default=os.path.join(os.path.dirname(HERE), "..", "shared", "examples"))
    ap.add_argument("--out", default=os.path.join(HERE, "data", "photos"))
    ap.add_argument("--json")
    ap.add_argument("--height", type=int, default=200)
    a = ap.parse_args()
    if not os.path.isdir(a.examples):
        sys.exit(f"no examples at {a.examples}")
    bin_ = relight_bin()
    os.makedirs(a.out, exist_ok=True)
    h = a.height
    summary = {}
    for d in sorted(glob.glob(os.path.join(a.examples, "composites", "*"))):
        name = os.path.basename(d)
        bg = glob.glob(os.path.join(d, "bg.*"))[0]
        rows = []
        for est in ESTIMATORS:
            lay = os.path.join(a.out, f"c_{name}_{est}")
            out = os.path.join(a.out, f"c_{name}_{est}.png")
            run([bin_, "harmonize", "--bg", bg, "--composite", os.path.join(d, "composite.png"),
                 "--mask", os.path.join(d, "mask.png"), "--out", out, "--layers", lay] + model_flag(est))
            result_crop(out, lay)
            rows.append(strip([tile(os.path.join(lay, "result_crop.png"), h), tile(os.path.join(lay, "albedo.png"), h),
                               tile(os.path.join(lay, "normals.png"), h), tile(os.path.join(lay, "depth.png"), h),
                               tile(os.path.join(lay, "refined_shading.png"), h),
                               tile(os.path.join(lay, "bg_normals.png"), h)], h))
            summary[f"composite {name} {est}"] = light_of(lay)
        Image.fromarray(np.concatenate(rows, 0)).save(os.path.join(a.out, f"composite_{name}.png"))
    fg_dir = os.path.join(a.examples, "foregrounds")
    fgs = sorted(glob.glob(os.path.join(fg_dir, "*")))
    probe = fgs[0] if fgs else None
    for bgp in sorted(glob.glob(os.path.join(a.examples, "backgrounds", "*"))):
        name = os.path.splitext(os.path.basename(bgp))[0]
        if probe is None:
            break
        rows = []
        for est in ESTIMATORS:
            lay = os.path.join(a.out, f"b_{name}_{est}")
            run([bin_, "compose", "--bg", bgp, "--fg", os.path.join(probe, "image.png"),
                 "--mask", os.path.join(probe, "mask.png"), "--scale", "0.01", "--out",
                 os.path.join(a.out, f"b_{name}_{est}.png"), "--layers", lay, "--max-size", "256"] + model_flag(est))
            rows.append(strip([tile(bgp, h), tile(os.path.join(lay, "bg_albedo.png"), h),
                               tile(os.path.join(lay, "bg_normals.png"), h),
                               tile(os.path.join(lay, "bg_shading.png"), h)], h))
            summary[f"background {name} {est}"] = light_of(lay)
        Image.fromarray(np.concatenate(rows, 0)).save(os.path.join(a.out, f"background_{name}.png"))
    classroom = os.path.join(a.examples, "backgrounds", "classroom.jpeg")
    for fg in fgs:
        name = os.path.basename(fg)
        rows = []
        for est in ESTIMATORS:
            lay = os.path.join(a.out, f"f_{name}_{est}")
            out = os.path.join(a.out, f"f_{name}_{est}.png")
            run([bin_, "compose", "--bg", classroom, "--fg", os.path.join(fg, "image.png"),
                 "--mask", os.path.join(fg, "mask.png"), "--out", out, "--layers", lay] + model_flag(est))
            result_crop(out, lay)
            rows.append(strip([tile(os.path.join(lay, "result_crop.png"), h), tile(os.path.join(lay, "albedo.png"), h),
                               tile(os.path.join(lay, "normals.png"), h), tile(os.path.join(lay, "depth.png"), h),
                               tile(os.path.join(lay, "refined_shading.png"), h)], h))
        Image.fromarray(np.concatenate(rows, 0)).save(os.path.join(a.out, f"foreground_{name}.png"))
    for k, v in summary.items():
        d = np.array(v["direction"])
        c, ca = v.get("color", [1, 1, 1]), v.get("ambient_color", [1, 1, 1])
        print(f"{k:40s} direction ({d[0]:+.2f}, {d[1]:+.2f}, {d[2]:+.2f}) strength {v['strength']:.3f} "
              f"ambient {v['ambient']:.3f} colour ({c[0]:.2f}, {c[1]:.2f}, {c[2]:.2f}) "
              f"ambient colour ({ca[0]:.2f}, {ca[1]:.2f}, {ca[2]:.2f})")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(summary, fh, indent=1)


if __name__ == "__main__":
    main()
