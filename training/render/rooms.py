#!/usr/bin/env python3
"""Held-out composites in furnished rooms, for training/composite_eval.py.

The re-shader's held-out renders (render.py, ids 9, 19, ...) show an object
on a floor before a wall and nothing else, so a light estimate that reads
props and lamps (lights.py, the light network) cannot show its gain there.
These scenes are render.py's (its layout, object at the centre, camera,
files: bg, comp_a, comp_b, mask, truth.npz, meta.json) furnished the way
lights.py's are: 1-4 props on the floor around the object (never in front
of it, never touching it, most in view), and light A a lamp in the room in half the
scenes (lights.py's `near`), both lights with layers.py's strong tints in
half of them. meta.json's "extra" lists the props and whether A is a lamp.

Ids 390000 and up (no other generator draws them; held out only: "select"
even ids, "test" odd). Never trained on.

Usage: rooms.py --out training/data/rooms_held --start 390000 --count 40
Resumable and parallel-safe, like render.py.
"""

from __future__ import annotations

import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import geometry as G  # noqa: E402
import layers as L  # noqa: E402
import lights as LI  # noqa: E402
import render as R  # noqa: E402

ROOMS_SEED = 20261223


def describe(scene_id):
    """render.py's scene with lights.py's props and lamps (module doc)."""
    desc = R.describe(scene_id)
    rng = np.random.default_rng([ROOMS_SEED, scene_id])
    desc["la"] = L.strong_tint(rng, desc["la"])
    desc["lb"] = L.strong_tint(rng, desc["lb"])
    lamp = rng.random() < 0.5
    if lamp:
        desc["la"] = LI.near(rng, desc["la"], desc)
    wall_z = desc["wall_z"] if desc["has_back"] else -3.0
    side_x = desc["side_x"] if desc["side"] else 3.0
    props = []
    for _ in range(int(rng.integers(1, 5))):
        kind, parts = G.make_object(rng)
        s = rng.uniform(0.35, 0.9)
        for _ in range(50):  # beside or behind the object, clear of it, mostly in view
            x = rng.uniform(-min(side_x - 0.4, 1.7), min(side_x - 0.4, 1.7))
            z = rng.uniform(wall_z + 0.4, 0.3)
            if np.hypot(x, z) >= 0.85 + 0.5 * s:
                break
        else:
            continue
        M = G.translate(x, 0, z) @ G.rot_y(rng.uniform(0, 2 * np.pi)) @ G.scale(s, s, s)
        tex = [R.texture(rng) for _ in parts]
        if rng.random() < 0.5:
            tex = [tex[0]] * len(parts)
        props.append({"kind": kind, "parts": parts, "M": M.tolist(), "textures": tex})
    desc["props"] = props
    desc["extra_meta"] = {"props": [p["kind"] for p in props], "lamp_a": bool(lamp),
                          "lamp_dist": desc["la"].get("dist")}
    return desc


def main():
    ap = R.scene_parser(__doc__, os.path.join(HERE, "..", "data", "rooms_held"), 390000, 40, 64, "256x192")
    a = ap.parse_args()
    R.render_ids(a, lambda mi, sid, size: R.render_scene(mi, sid, a.out, a.spp, size, describe, LI.add_props))


if __name__ == "__main__":
    main()
