#!/usr/bin/env python3
"""Training data for the learned light direction (training/light_train.py).

A background photo says where its light comes from mostly through what is
*in* it: the shadows its props cast, the bright and dark sides of furniture,
a side wall. A floor and a back wall alone leave the light's left/right
component unobservable (training/light_fit_check.py). So each scene here is
render.py's seeded layout (floor, maybe a back wall, maybe a side wall,
camera) with 0-4 props from the object generator (boxes, stacks, tables,
chairs, shelves, cups, vases, blobs, spheres, tori, lamps) standing on the
floor around the centre, some scenes none (the re-shader's held-out
backgrounds have none: the net must also say something sensible there).
Per scene, LIGHTS lights over the same geometry (render.py's sampler:
sun or small distant sphere, from the front or behind, grazing to overhead,
ambient environment, layers.py's strong tints in half of them; from ids
201000 / 291000 on, half of them moved into the room as lamps, `near`):

  l{id}.npz   img: [LIGHTS, H, W, 3] linear HDR RGB (float16; the training
              camera pipeline picks exposure, white balance, tone, noise)
              dir: [LIGHTS, 3] the toward-light direction in camera space
              (x right, y up, z to the viewer); ambient_share: [LIGHTS]
              ambient / (strength + ambient) in shading units
  l{id}.json  scene id, props, lights (render.py's light_meta), timings

Scene ids default to 200000 and up: the re-shader's data (0-399, held out
9, 19, ...), the layers' (10000+, held out 90000+) are never drawn. The
held-out light scenes are 290000+ (`--start 290000 --count 60`).

Usage: lights.py --out DIR --start 200000 --count N [--lights 3] [--spp 32] [--size 192x144]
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
import geometry as G  # noqa: E402
import layers as L  # noqa: E402
import render as R  # noqa: E402

LIGHTS_SEED = 20261222


NEAR_SHARE = 0.5


def has_near(scene_id):
    """Scenes with near lights: ids from 201000 (training) and 291000 (held
    out). The first 1,000 training and 60 held-out scenes (200000+, 290000+)
    were rendered before near lights and keep their far lights only."""
    return 201000 <= scene_id < 290000 or scene_id >= 291000


def near(rng, light, desc):
    """`light` moved into the room as a lamp: a small sphere 1-3.5 units from
    the scene's centre, 0.9-3 units high, in front of the back wall and inside
    the side wall, so walls and floor fall off away from it (a desk lamp, a
    pendant, a lamp by a wall). Its irradiance at the centre stays `light`'s;
    the direction the net learns is from the centre (where objects go) to it."""
    _, tgt, _ = R.cam_frame(desc)
    wall_z = desc["wall_z"] + 0.15 if desc["has_back"] else -2.5
    half_x = desc["side_x"] - 0.15 if desc["side"] else 2.5
    for _ in range(100):
        p = np.array([rng.uniform(-half_x, half_x), rng.uniform(0.9, 3.0), rng.uniform(wall_z, 2.5)])
        dist = float(np.linalg.norm(p - tgt))
        if 1.0 <= dist <= 3.5:
            break
    radius = rng.uniform(0.04, 0.25)
    return {**light, "dir_world": ((p - tgt) / dist).tolist(), "dist": dist, "soft": True,
            "soft_angle_deg": float(np.degrees(2 * np.arctan(radius / dist)))}


def describe(scene_id, n_lights):
    """render.py's layout plus props; `n_lights` lights over it."""
    desc = R.describe(scene_id)
    rng = np.random.default_rng([LIGHTS_SEED, scene_id])
    back = rng.random() < 0.25
    lights = [L.strong_tint(rng, R.light_sample(rng, back and rng.random() < 0.7)) for _ in range(n_lights)]
    if has_near(scene_id):
        near_rng = np.random.default_rng([LIGHTS_SEED, scene_id, 7])  # its own stream: older ids unchanged
        lights = [near(near_rng, l, desc) if near_rng.random() < NEAR_SHARE else l for l in lights]
    far = [l for l in lights if "dist" not in l]
    # Walls were chosen for render.py's two lights; keep the side wall only
    # where no far light of ours is on its side (it would shadow the whole
    # scene). Near lights sit inside the room, in front of its walls.
    if any(desc["side"] * l["dir_world"][0] > 0 for l in far):
        desc["side"] = 0
    if desc["has_back"] and any(np.array(l["dir_world"])[2] < 0.15 for l in far):
        desc["has_back"] = False  # the wall would shadow the whole scene from a light behind it
    props = []
    n_props = 0 if rng.random() < 0.2 else int(rng.integers(1, 5))
    wall_z = desc["wall_z"] if desc["has_back"] else -3.0
    side_x = desc["side_x"] if desc["side"] else 3.0
    keep_centre = rng.random() < 0.5  # render.py's object at the centre is one more prop
    if keep_centre:
        props.append({"kind": desc["kind"], "parts": desc["parts"],
                      "M": (G.rot_y(desc["obj_rot"]) @ G.scale(*[desc["obj_scale"]] * 3)).tolist(),
                      "textures": desc["textures"]["obj"]})
    for _ in range(n_props):
        kind, parts = G.make_object(rng)
        s = rng.uniform(0.35, 0.9)
        x = rng.uniform(-side_x + 0.4, side_x - 0.4) if desc["side"] else rng.uniform(-2.0, 2.0)
        z = rng.uniform(wall_z + 0.4, 1.0)
        M = G.translate(x, 0, z) @ G.rot_y(rng.uniform(0, 2 * np.pi)) @ G.scale(s, s, s)
        tex = [R.texture(rng) for _ in parts]
        if rng.random() < 0.5:
            tex = [tex[0]] * len(parts)
        props.append({"kind": kind, "parts": parts, "M": M.tolist(), "textures": tex})
    desc["lights"] = lights
    desc["props"] = props
    return desc


def add_props(mi, sc, desc, tmpdir, matte=None):
    """The props as Mitsuba shapes (render.py's `add_parts`, per prop); for
    render.py's mattes black ("all") or left out ("object")."""
    if matte == "object":
        return sc
    T = mi.ScalarTransform4f
    black = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.0, 0.0, 0.0]}}
    for j, p in enumerate(desc["props"]):
        bsdfs = [black if matte else
                 {"type": "diffuse", "reflectance": {"type": "bitmap", "bitmap": mi.Bitmap(img), "raw": True,
                                                     "to_uv": T().scale([2, 2, 1])}} for img, _ in p["textures"]]
        R.add_parts(mi, sc, p["parts"], np.array(p["M"]), bsdfs, tmpdir, f"prop{j}_", f"prop{j}_")
    return sc


def render_scene(mi, scene_id, out, spp, size, n_lights):
    final = os.path.join(out, f"l{scene_id:06d}")
    if os.path.exists(final + ".json"):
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
        desc = describe(scene_id, n_lights)
        _, _, Rm = R.cam_frame(desc)
        imgs, dirs, shares, metas = [], [], [], []
        for k, light in enumerate(desc["lights"]):
            sc = R.build(mi, desc, tmp, light, False, spp=spp, size=size, aov=False, seed=scene_id * 8 + k)
            img = R.render(mi, add_props(mi, sc, desc, tmp))[..., :3]
            m = R.light_meta(light, Rm, 1.0)
            m["near_dist"] = light.get("dist")  # None for a far light
            imgs.append(img.astype(np.float16))
            dirs.append(m["direction_cam"])
            shares.append(m["ambient"] / max(m["strength"] + m["ambient"], 1e-9))
            metas.append(m)
        np.savez_compressed(os.path.join(tmp, "l.npz"), img=np.stack(imgs), dir=np.array(dirs, np.float32),
                            ambient_share=np.array(shares, np.float32))
        meta = {"id": scene_id, "size": list(size), "spp": spp, "props": [p["kind"] for p in desc["props"]],
                "has_back_wall": bool(desc["has_back"]), "side_wall": int(desc["side"]), "lights": metas,
                "seconds": time.time() - t0, "variant": mi.variant()}
        # Publish: the arrays first, the record last (its presence means done).
        os.replace(os.path.join(tmp, "l.npz"), final + ".npz")
        with open(final + ".json.part", "w") as fh:
            json.dump(meta, fh, indent=1)
        os.replace(final + ".json.part", final + ".json")
        return f"done {time.time() - t0:.1f}s {len(desc['props'])} props"
    finally:
        R.release(tmp, lock)


def main():
    ap = R.scene_parser(__doc__, os.path.join(HERE, "..", "data", "lights"), 200000, 600, 32, "192x144")
    ap.add_argument("--lights", type=int, default=3)
    a = ap.parse_args()
    R.render_ids(a, lambda mi, sid, size: render_scene(mi, sid, a.out, a.spp, size, a.lights))


if __name__ == "__main__":
    main()
