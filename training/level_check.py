#!/usr/bin/env python3
"""Where the pasted object's albedo level goes wrong: in the paste, or already in one photo.

composite_eval.py's "albedo_level" is the object's albedo over the truth,
relative to the same ratio around it in the crop (1 = the decomposition puts
the object and the scene in the same units). On the held-out renders it is
off by a median factor of ~1.4, and that level error is most of what keeps
the composite's PSNR low. Two explanations predict different things:

  paste    the object lit by light B sits among surroundings lit by A, so
           its brightness is ambiguous between albedo and light. Then
           decomposing the object in its own photo (comp_b, consistent)
           or in the true composite (comp_a) would fix the level;
  network  the intrinsic network misjudges an object's albedo relative to
           its surroundings even in a consistent photo. Then the error is
           the same in all three.

For every held-out render scene this runs `relight harmonize --layers` on
three images with the same mask and reads the object's albedo ratio:

  x     the paste (comp_b's object on comp_a), what composite_eval scores;
  src   comp_b itself (the object in its own photo, as `compose` could
        decompose it), relative to the paste's surroundings;
  a     comp_a (the object already lit by A), relative to the paste's.

Prints the median and the median factor off (exp median |log|) per split.
Measured 2026-12-23 (stop 31), shipped layers of e69d0e7:
  select  x 1.105 / 1.54   src 1.163 / 1.48   a 0.948 / 1.37
  test    x 1.153 / 1.38   src 1.109 / 1.49   a 0.843 / 1.47
The object's ratio is within a few percent in x and src (the network reads
the object the same way with or without its own surroundings), and the
consistent comp_a is off as much: the "network" explanation. Decomposing
the object in its own photo would not help; a better intrinsic network would.

Usage: level_check.py [--split S] [--flags "--model intrinsic=F"] [--json F]   (needs training/run.sh render-held-out and a release build)
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from composite_eval import albedo_ratios, held_out_scenes, load_scene, run, save  # noqa: E402
from layers_eval import split_of  # noqa: E402
from prepare import linear_to_srgb, relight_bin  # noqa: E402


def object_ratios(bin_, bg, comp, mask_path, mask, z, tmp, name, flags=()):
    """(object, surroundings) albedo ratios (composite_eval.albedo_ratios) in `comp`'s decomposition."""
    lay = os.path.join(tmp, "lay_" + name)
    run(bin_, bg, comp, mask_path, os.path.join(tmp, "out_" + name + ".png"), list(flags), layers=lay)
    return albedo_ratios(lay, z, mask)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=os.path.join(HERE, "data", "render"))
    ap.add_argument("--json", default=None)
    ap.add_argument("--split", default="all", choices=["select", "test", "all"],
                    help="only this split's scenes (select for a choice, test read once)")
    ap.add_argument("--flags", default="",
                    help="extra harmonize flags, e.g. \"--model intrinsic=cand.onnx\" for a candidate net")
    a = ap.parse_args()
    bin_ = relight_bin()
    flags = a.flags.split()
    rows = []
    for d in held_out_scenes(a.data, "render", a.split):
        meta, z, mask_path, bg, mask, _, _, lin = load_scene(d)
        with tempfile.TemporaryDirectory() as tmp:
            x = os.path.join(tmp, "x.png")
            save(x, linear_to_srgb(lin))
            r = {name: object_ratios(bin_, bgp, comp, mask_path, mask, z, tmp, name, flags)
                 for name, comp, bgp in (("x", x, bg),
                                         ("src", os.path.join(d, "comp_b.png"), os.path.join(d, "comp_b.png")),
                                         ("a", os.path.join(d, "comp_a.png"), bg))}
        around = max(r["x"][1], 1e-6)
        row = {"id": meta["id"], "split": split_of("render", meta["id"]), "raw": r,
               **{k: r[k][0] / around for k in ("x", "src", "a")}}
        print(json.dumps(row), flush=True)
        rows.append(row)
    summary = {}
    for split in ("select", "test"):
        sel = [row for row in rows if row["split"] == split]
        if not sel:
            continue
        summary[split] = {k: {"median": float(np.median([row[k] for row in sel])),
                              "factor_off": float(np.exp(np.median([abs(np.log(row[k])) for row in sel])))}
                          for k in ("x", "src", "a")}
        print(split, json.dumps(summary[split]))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump({"summary": summary, "scenes": rows}, fh, indent=1)


if __name__ == "__main__":
    main()
