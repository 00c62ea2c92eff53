#!/usr/bin/env python3
"""Training data for the learned layers (normals now; albedo/RGB shading and depth kept for later).

Scenes come from render.py's seeded generator (`describe`), under ids that
the re-shader's data never use (default 10000 and up; its held-out scenes
9, 19, ... 299 stay held out for every model). Each light's colour is made
stronger than the re-shader's mild tints in half the scenes (warm, cool or
any hue), so a model can learn that the light's colour belongs to the
shading. Per scene, two lights A and B over the same geometry:

  truth.npz   img_a, img_b: linear HDR RGB (float16, exposure not applied:
              the training-time camera pipeline picks its own);
              A: albedo (float16), N: camera-space normals (x right, y up,
              z to the viewer; float16), D: ray distance (float16),
              mask: the object's pixel coverage (uint8, 0-255),
              valid: geometry seen (not sky) with a unit normal
  meta.json   scene id, object kind, lights, timings

Fewer samples than the re-shader's data (16 spp): normals and albedo come
from the AOV pass, which converges far faster than path-traced shading,
and the camera-noise augmentation adds more noise than 16 spp leaves.

Usage: layers.py --out DIR --start 10000 --count N [--spp 16] [--size 256x192]
Resumable (finished scenes skipped) and parallel-safe, like render.py.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import render as R  # noqa: E402

LAYERS_SEED = 20261216


def strong_tint(rng, light):
    """Half the scenes: a clearly coloured light (luminance kept)."""
    if rng.random() < 0.5:
        return light
    kind = rng.random()
    if kind < 0.4:  # warm (tungsten, sunset) or cool (shade, overcast)
        t = 1.0 + rng.uniform(-0.6, 0.6) * np.array([1.0, 0.15, -1.0])
    else:  # any hue, moderately saturated
        t = R.hsv(rng.random(), rng.uniform(0.15, 0.5), 1.0)
    t = np.clip(t, 0.05, None)
    t = t / (t @ R.LUM)
    a = 1.0 + rng.uniform(-0.4, 0.4) * np.array([-1.0, 0.0, 1.0])
    a = np.clip(a, 0.05, None)
    a = a / (a @ R.LUM)
    return {**light, "tint": t.tolist(), "ambient_tint": a.tolist()}


def describe(scene_id):
    desc = R.describe(scene_id)
    rng = np.random.default_rng([LAYERS_SEED, scene_id])
    desc["la"] = strong_tint(rng, desc["la"])
    desc["lb"] = strong_tint(rng, desc["lb"])
    return desc


def render_scene(mi, scene_id, out, spp, size):
    final = os.path.join(out, f"l{scene_id:05d}")
    if os.path.exists(os.path.join(final, "meta.json")):
        return "skip"
    os.makedirs(out, exist_ok=True)
    lock = R.take_lock(final)
    if lock is None:
        return "locked"
    tmp = final + f".tmp{os.getpid()}"
    try:
        t0 = time.time()
        shutil.rmtree(tmp, ignore_errors=True)
        os.makedirs(tmp)
        desc = describe(scene_id)
        s0 = scene_id * 8
        ca = R.render(mi, R.build(mi, desc, tmp, desc["la"], True, spp=spp, size=size, seed=s0 + 1))
        cb = R.render(mi, R.build(mi, desc, tmp, desc["lb"], True, spp=spp, size=size, aov=False, seed=s0 + 2))
        mk = R.render(mi, R.build(mi, desc, tmp, None, True, "object", spp=8, size=size, aov=False, seed=s0 + 4))
        mask = np.clip(1.0 - mk[..., :3] @ R.LUM, 0, 1)
        _, _, Rm = R.cam_frame(desc)
        N = ca[..., 6:9] @ Rm.T
        nlen = np.linalg.norm(N, axis=-1, keepdims=True)
        valid = (nlen[..., 0] > 0.5) & (ca[..., 3:6].max(axis=-1) > 1e-4)
        N = np.where(valid[..., None], N / (nlen + 1e-9), 0.0)
        np.savez_compressed(
            os.path.join(tmp, "truth.npz"),
            img_a=ca[..., :3].astype(np.float16), img_b=cb[..., :3].astype(np.float16),
            A=ca[..., 3:6].astype(np.float16), N=N.astype(np.float16), D=ca[..., 9].astype(np.float16),
            mask=np.round(mask * 255).astype(np.uint8), valid=valid,
        )
        meta = {
            "id": scene_id, "kind": desc["kind"], "size": list(size), "spp": spp,
            "light_a": R.light_meta(desc["la"], Rm, 1.0), "light_b": R.light_meta(desc["lb"], Rm, 1.0),
            "has_back_wall": desc["has_back"], "side_wall": desc["side"],
            "mask_fraction": float(mask.mean()), "seconds": time.time() - t0, "variant": mi.variant(),
        }
        with open(os.path.join(tmp, "meta.json"), "w") as fh:
            json.dump(meta, fh, indent=1)
        R.publish(tmp, final)
        return f"done {time.time() - t0:.1f}s {desc['kind']}"
    finally:
        R.release(tmp, lock)


def main():
    a = R.scene_parser(__doc__, os.path.join(HERE, "..", "data", "layers"), 10000, 100, 16, "256x192").parse_args()
    R.render_ids(a, lambda mi, sid, size: render_scene(mi, sid, a.out, a.spp, size))


if __name__ == "__main__":
    main()
