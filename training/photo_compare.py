#!/usr/bin/env python3
"""Side by side on every shared photo: `relight` with flags A | flags B.

Composes every foreground of ../shared/examples/foregrounds onto every
background (default placement, `relight compose`) and harmonizes the two
shared composites, once with each flag set, and writes one strip per
composite (the object's crop as the app cuts it: A | B, with the naive
paste first for the two shared composites) plus a
contact sheet of all of them, to look at before calling a change better.
`--layer normals` (repeatable) appends that layer of the two runs' layer
exports (A | B, e.g. `normals`, `albedo`, `shading`, `depth`) to each strip;
`--a-bin` runs A with another build (a previous embedded network).
The photos are not the project's; the output goes outside the repository.

Usage:
    photo_compare.py --a "--albedo-parts exposure,curve" --b "" --out /tmp/photos
    photo_compare.py --a-bin /tmp/relight_prev --layer normals --out /tmp/photos
"""

from __future__ import annotations

import argparse
import os
import shlex
import subprocess
import sys

import numpy as np
from PIL import Image

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from prepare import EXAMPLES, example_jobs, relight_bin  # noqa: E402

def run(binary, args, flags, out, layers=None):
    cmd = [binary] + args + ["--out", out] + flags + (["--layers", layers] if layers else [])
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(r.stderr.strip()[-400:])


def object_box(layers, shape):
    """The object's crop rect (full resolution) from a layer export, else the whole image."""
    import json

    try:
        c = json.load(open(os.path.join(layers, "layers.json")))["crop"]
        return c["x"], c["y"], c["x"] + c["width"], c["y"] + c["height"]
    except (OSError, KeyError, ValueError):
        return 0, 0, shape[1], shape[0]


def layer_rgb8(im):
    """A layer PNG as 8-bit RGB: the shading and depth exports are 16-bit
    grey, which PIL's convert("RGB") clips to white instead of scaling."""
    if im.mode.startswith("I"):
        im = Image.fromarray((np.asarray(im, dtype=np.float64) / 257.0).clip(0, 255).astype(np.uint8))
    return im.convert("RGB")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--a", default="", help="flags of the left result (e.g. the previous default)")
    ap.add_argument("--b", default="", help="flags of the right result")
    ap.add_argument("--out", required=True)
    ap.add_argument("--height", type=int, default=240, help="strip height in pixels")
    ap.add_argument("--a-bin", default=None, help="relight binary for A (default: the one for B)")
    ap.add_argument("--layer", action="append", default=[],
                    help="also show this layer PNG of both runs' layer exports (repeatable)")
    a = ap.parse_args()
    if not os.path.isdir(EXAMPLES):
        sys.exit(f"no shared examples at {EXAMPLES}")
    os.makedirs(a.out, exist_ok=True)
    binary = relight_bin()
    binary_a = a.a_bin or binary
    strips = []
    for name, args in example_jobs():
        pa, pb = os.path.join(a.out, f"{name}.a.png"), os.path.join(a.out, f"{name}.b.png")
        layers = os.path.join(a.out, f"{name}.layers")
        layers_b = os.path.join(a.out, f"{name}.b.layers")
        try:
            run(binary_a, args, shlex.split(a.a), pa, layers)
            run(binary, args, shlex.split(a.b), pb, layers_b if a.layer else None)
        except RuntimeError as e:
            print(f"{name}: relight failed: {e}", file=sys.stderr)
            continue
        ia, ib = Image.open(pa).convert("RGB"), Image.open(pb).convert("RGB")
        x0, y0, x1, y1 = object_box(layers, np.asarray(ia).shape)
        tiles = [im.crop((x0, y0, x1, y1)) for im in (ia, ib)]
        if args[0] == "harmonize":
            tiles.insert(0, Image.open(args[args.index("--composite") + 1]).convert("RGB").crop((x0, y0, x1, y1)))
        for layer in a.layer:
            for d in (layers, layers_b):
                path = os.path.join(d, f"{layer}.png")
                if os.path.exists(path):
                    tiles.append(layer_rgb8(Image.open(path)))
                else:
                    print(f"{name}: no {layer}.png in {d}", file=sys.stderr)
        h = a.height
        tiles = [t.resize((max(1, round(t.width * h / t.height)), h)) for t in tiles]
        strip = np.concatenate([np.asarray(t) for t in tiles], 1)
        Image.fromarray(strip).save(os.path.join(a.out, f"{name}.strip.png"))
        strips.append(strip)
        print(f"{name}: done", flush=True)
    if strips:
        w = max(s.shape[1] for s in strips)
        sheet = np.concatenate([np.pad(s, ((0, 4), (0, w - s.shape[1]), (0, 0))) for s in strips], 0)
        Image.fromarray(sheet).save(os.path.join(a.out, "sheet.png"))


if __name__ == "__main__":
    main()
