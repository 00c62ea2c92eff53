#!/usr/bin/env python3
"""Light-direction error of the app's background light, on held-out renders.

Two sets, each split into "select" (the only one any choice looked at) and
"test" (reported, never chosen on):

  props   training/data/lights_held (render/lights.py ids 290000-290059:
          layouts with 0-4 props, 3 lights each; select = even ids, test =
          odd), each light's image through a seeded camera pipeline
          (layers_train.camera, so exposure, white balance, tone, noise and
          JPEG differ per image), written once as PNG
  near    the same from training/data/lights_held_near (ids 291000-291039:
          half the lights are lamps in the room, render/lights.py `near`;
          the truth is the direction from the scene's centre to the lamp)
  plain   the re-shader's held-out backgrounds (training/data/render bg.png,
          floor and walls only, no props; select id % 20 == 9, test 19),
          light A

For each image and variant, `relight estimate-light --json FLAGS` gives the
light; the error is the angle between its direction and the true one (the
renderer's toward-light direction in camera space). Printed: median, mean
and share within 25 degrees, per set, per variant.

Usage: light_eval.py [--split select|test] [--variant NAME=FLAGS ...] [--json F]
Default variants: classical (`--model light=classical`), learned (the default).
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

DATA = os.path.join(HERE, "data")


def angle(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    c = a @ b / (np.linalg.norm(a) * np.linalg.norm(b) + 1e-12)
    return float(np.degrees(np.arccos(np.clip(c, -1, 1))))


def props_images(split, folder="lights_held"):
    """(png path, true direction, name) of a lights.py held-out set, PNGs made on first use."""
    from layers_train import camera

    out_dir = os.path.join(DATA, folder + "_png")
    os.makedirs(out_dir, exist_ok=True)
    items = []
    for f in sorted(glob.glob(os.path.join(DATA, folder, "l*.json"))):
        sid = json.load(open(f))["id"]
        if (sid % 2 == 0) != (split == "select"):
            continue
        z = None
        dirs = np.load(f[:-5] + ".npz")["dir"]
        for k, d in enumerate(dirs):
            p = os.path.join(out_dir, f"l{sid}_{k}.png")
            if not os.path.exists(p):
                if z is None:
                    z = np.load(f[:-5] + ".npz")["img"]
                x = camera(np.random.default_rng([5, sid, k]), z[k].astype(np.float32))
                Image.fromarray((np.clip(x, 0, 1) * 255 + 0.5).astype(np.uint8)).save(p)
            items.append((p, d.tolist(), f"l{sid}_{k}"))
    return items


def plain_images(split):
    items = []
    for d in sorted(glob.glob(os.path.join(DATA, "render", "s*"))):
        if not os.path.exists(os.path.join(d, "meta.json")):
            continue
        meta = json.load(open(os.path.join(d, "meta.json")))
        if meta["id"] % 20 != (9 if split == "select" else 19):
            continue
        items.append((os.path.join(d, "bg.png"), meta["light_a"]["direction_cam"], os.path.basename(d)))
    return items


def estimate(binary, png, flags):
    r = subprocess.run([binary, "estimate-light", "--image", png, "--json"] + flags, capture_output=True,
                       text=True, timeout=300)
    if r.returncode != 0:
        raise RuntimeError(f"relight failed on {png}: {r.stderr.strip()[:300]}")
    return json.loads(r.stdout)


def summary(errs):
    e = np.array(errs)
    return {"n": int(len(e)), "median_deg": float(np.median(e)), "mean_deg": float(np.mean(e)),
            "within_25deg": float(np.mean(e <= 25))}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--split", default="select", choices=["select", "test"])
    ap.add_argument("--variant", action="append", default=None, help="NAME=FLAGS (relight flags, space-separated)")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    variants = a.variant or ["classical=--model light=classical", "learned="]
    variants = [(v.split("=", 1)[0], v.split("=", 1)[1].split()) for v in variants]
    binary = relight_bin()
    sets = {"props": props_images(a.split), "near": props_images(a.split, "lights_held_near"),
            "plain": plain_images(a.split)}
    res = {"split": a.split, "binary": binary, "sets": {}}
    for set_name, items in sets.items():
        res["sets"][set_name] = {}
        for name, flags in variants:
            per = []
            for png, truth, label in items:
                light = estimate(binary, png, flags)
                per.append({"image": label, "error_deg": angle(light["direction"], truth),
                            "direction": light["direction"], "truth": truth,
                            "strength": light["strength"], "ambient": light["ambient"]})
            s = summary([p["error_deg"] for p in per])
            res["sets"][set_name][name] = {**s, "images": per}
            print(f"{a.split} {set_name:5s} {name:12s} n={s['n']:3d} median {s['median_deg']:5.1f} deg, "
                  f"mean {s['mean_deg']:5.1f}, within 25 deg {100 * s['within_25deg']:4.0f}%", flush=True)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(res, fh, indent=1)


if __name__ == "__main__":
    main()
