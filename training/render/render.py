#!/usr/bin/env python3
"""Deterministic scene generator + Mitsuba 3 renderer for re-shading training data.

Each scene id gives (seeded) one object on a textured floor (and maybe walls),
camera, and two lights A and B (directional or a small distant sphere for soft
shadows, plus a constant-radiance environment for ambient light, each with a
colour). Renders, all diffuse-only path tracing (shadows, AO, interreflection):

  bg.png       background without the object, light A        (sRGB 8-bit)
  comp_a.png   with the object, light A                       (sRGB 8-bit)
  comp_b.png   with the object, light B                       (sRGB 8-bit)
  mask.png     the object's pixel coverage (linear 8-bit)
  truth.npz    S_a, S_b: true shading (luminance of image / luminance of albedo,
               in the units of the written images, i.e. after the exposure;
               valid only where the pixel is entirely geometry, `cover`);
               A_a: albedo; N: camera-space normals (x right, y up, z to viewer);
               D: ray distance; valid_a/valid_b; mask (float coverage)
  meta.json    lights in camera space and true shading units, exposure, object...

Usage: render.py --out DIR --start 0 --count N [--spp 64] [--size 256x192]
Resumable (finished scenes are skipped), parallel-safe (a lock file per scene).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import geometry as G  # noqa: E402

LUM = np.array([0.2126, 0.7152, 0.0722])
BASE_SEED = 20261214


def pick_variant():
    """llvm_ad_rgb when it works here (needs libllvm19), else scalar_rgb."""
    probe = (
        "import mitsuba as mi; mi.set_variant('llvm_ad_rgb');"
        "s=mi.load_dict({'type':'scene','s':{'type':'sphere'},'c':{'type':'perspective',"
        "'film':{'type':'hdrfilm','width':8,'height':8}}});mi.render(s,spp=1)"
    )
    try:
        r = subprocess.run([sys.executable, "-c", probe], capture_output=True, timeout=120)
        if r.returncode == 0:
            return "llvm_ad_rgb"
    except Exception:
        pass
    return "scalar_rgb"


# ---------------------------------------------------------------- textures
def hsv(h, s, v):
    i = int(h * 6) % 6
    f = h * 6 - int(h * 6)
    p, q, t = v * (1 - s), v * (1 - f * s), v * (1 - (1 - f) * s)
    return np.array([(v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q)][i])


def colour(rng):
    c = hsv(rng.random(), rng.uniform(0.0, 0.85) ** 1.3, rng.uniform(0.15, 0.95))
    return np.clip(c ** 2.2 * 0.9, 0.02, 0.9)  # linear albedo


def smooth_noise(rng, n, cells):
    g = rng.random((cells + 1, cells + 1))
    x = np.linspace(0, cells, n, endpoint=False)
    i = x.astype(int)
    f = x - i
    f = f * f * (3 - 2 * f)
    a = g[i][:, i] * (1 - f)[None, :] + g[i][:, i + 1] * f[None, :]
    b = g[i + 1][:, i] * (1 - f)[None, :] + g[i + 1][:, i + 1] * f[None, :]
    return a * (1 - f)[:, None] + b * f[:, None]


def texture(rng, n=256):
    kind = rng.choice(["solid", "checker", "stripes", "noise", "dots", "noise2"])
    c1, c2 = colour(rng), colour(rng)
    yy, xx = np.mgrid[0:n, 0:n] / n
    if kind == "solid":
        t = np.zeros((n, n))
    elif kind == "checker":
        k = rng.integers(2, 12)
        t = ((np.floor(xx * k) + np.floor(yy * k)) % 2).astype(float)
    elif kind == "stripes":
        k = rng.integers(2, 16)
        a = rng.uniform(0, np.pi)
        t = (np.sin((xx * np.cos(a) + yy * np.sin(a)) * k * 2 * np.pi) > rng.uniform(-0.5, 0.5)).astype(float)
    elif kind == "dots":
        k = rng.integers(3, 12)
        t = (((xx * k) % 1 - 0.5) ** 2 + ((yy * k) % 1 - 0.5) ** 2 < rng.uniform(0.02, 0.15)).astype(float)
    elif kind == "noise":
        t = smooth_noise(rng, n, int(rng.integers(2, 10)))
    else:
        t = 0.6 * smooth_noise(rng, n, int(rng.integers(2, 6))) + 0.4 * smooth_noise(rng, n, int(rng.integers(10, 30)))
    img = c1[None, None, :] * (1 - t[..., None]) + c2[None, None, :] * t[..., None]
    return np.ascontiguousarray(img.astype(np.float32)), str(kind)


# ---------------------------------------------------------------- scene description
def light_sample(rng, allow_back):
    """Toward-light direction in world space (camera looks roughly along -z),
    strength (irradiance) and ambient radiance, colours, hard or soft."""
    r = rng.random()
    if allow_back and r < 0.3:
        phi = rng.uniform(np.pi * 1.15, np.pi * 1.85)  # from behind the object (-z)
        theta = np.radians(rng.uniform(20, 80))
    else:
        phi = rng.uniform(0.05 * np.pi, 0.95 * np.pi)  # from the camera's side (+z)
        theta = np.radians(rng.uniform(5, 85) if rng.random() < 0.7 else rng.uniform(70, 88))  # grazing
    d = np.array([np.sin(theta) * np.cos(phi), np.cos(theta), np.sin(theta) * np.sin(phi)])
    warm = rng.random()
    tint = np.array([1.0, 1.0, 1.0]) + rng.uniform(-0.25, 0.25) * np.array([1.0, 0.1, -1.0]) * (warm < 0.7)
    tint = tint * (1 + rng.uniform(-0.08, 0.08, 3))
    tint /= tint @ LUM
    amb_tint = np.array([1.0, 1.0, 1.0]) + rng.uniform(-0.3, 0.3) * np.array([-1.0, 0.0, 1.0])
    amb_tint /= amb_tint @ LUM
    strength = rng.uniform(1.0, 4.0)  # irradiance E; directional shading = E / pi
    ambient = rng.uniform(0.03, 0.6) * (strength / np.pi)
    if rng.random() < 0.1:
        ambient = rng.uniform(0.5, 1.5) * (strength / np.pi)  # overcast
    soft = rng.random() < 0.35
    return {
        "dir_world": d.tolist(),
        "irradiance": strength,
        "tint": tint.tolist(),
        "ambient_radiance": float(ambient),
        "ambient_tint": amb_tint.tolist(),
        "soft": bool(soft),
        "soft_angle_deg": float(rng.uniform(3, 15)) if soft else 0.0,
    }


def describe(scene_id):
    rng = np.random.default_rng([BASE_SEED, scene_id])
    kind, parts = G.make_object(rng)
    obj_rot = rng.uniform(0, 2 * np.pi)
    obj_scale = rng.uniform(0.8, 1.2)
    back = rng.random() < 0.25
    la = light_sample(rng, back)
    lb = light_sample(rng, back and rng.random() < 0.5)
    has_back = not (np.array(la["dir_world"])[2] < 0.15 or np.array(lb["dir_world"])[2] < 0.15)
    has_back = has_back and rng.random() < 0.8
    side = rng.choice([0, -1, 1], p=[0.6, 0.2, 0.2]) if has_back else 0
    if any(side * l["dir_world"][0] > 0 for l in (la, lb)):
        side = 0  # a side wall on the light's side would shadow the whole scene
    cam_el = np.radians(rng.uniform(8, 35))
    cam_az = rng.uniform(-0.5, 0.5)
    cam_dist = rng.uniform(2.6, 4.0)
    fov = rng.uniform(35, 50)
    textures = {"obj": [texture(rng) for _ in range(len(parts))], "floor": texture(rng), "wall": texture(rng),
                "side": texture(rng)}
    if rng.random() < 0.4:  # one material for the whole object
        textures["obj"] = [textures["obj"][0]] * len(parts)
    tile = {"floor": float(rng.uniform(1, 6)), "wall": float(rng.uniform(1, 5)), "obj": float(rng.integers(1, 3))}
    return {
        "id": scene_id, "kind": kind, "parts": parts, "obj_rot": obj_rot, "obj_scale": obj_scale,
        "la": la, "lb": lb, "has_back": bool(has_back), "side": int(side),
        "wall_z": float(-rng.uniform(1.0, 2.5)), "side_x": float(rng.uniform(1.3, 2.5)),
        "cam": {"el": cam_el, "az": cam_az, "dist": cam_dist, "fov": fov}, "textures": textures, "tile": tile,
    }


# ---------------------------------------------------------------- mitsuba scene
def cam_frame(desc):
    c = desc["cam"]
    tgt = np.array([0.0, 0.4 * desc["obj_scale"], 0.0])
    org = tgt + c["dist"] * np.array([np.sin(c["az"]) * np.cos(c["el"]), np.sin(c["el"]), np.cos(c["az"]) * np.cos(c["el"])])
    f = tgt - org
    f /= np.linalg.norm(f)
    r = np.cross(f, [0, 1, 0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    return org, tgt, np.stack([r, u, -f])  # rows: camera x, y, z in world


def build(mi, desc, tmpdir, light, with_object, matte=None, spp=64, size=(256, 192), aov=True, seed=0):
    """matte: None (the lit scene), "object" (only the object, black, under a
    white environment: 1 - image = its pixel coverage) or "all" (every shape
    black: 1 - image = geometry coverage; the rest of the pixel sees the sky)."""
    T = mi.ScalarTransform4f
    W, H = size
    org, tgt, _ = cam_frame(desc)
    sc = {"type": "scene"}
    inner = {"type": "path", "max_depth": 6 if matte is None else 1}
    if aov:
        sc["integrator"] = {"type": "aov", "aovs": "aa:albedo,nn:sh_normal,dd:depth", "inner": inner}
    else:
        sc["integrator"] = inner
    sc["sensor"] = {
        "type": "perspective", "fov": desc["cam"]["fov"], "fov_axis": "x",
        "to_world": T().look_at(origin=org.tolist(), target=tgt.tolist(), up=[0, 1, 0]),
        "sampler": {"type": "independent", "sample_count": spp, "seed": seed},
        "film": {"type": "hdrfilm", "width": W, "height": H, "rfilter": {"type": "box"}, "pixel_format": "rgb"},
    }

    def bsdf(tex, tile):
        if matte is not None:
            return black
        img, _ = tex
        return {"type": "diffuse", "reflectance": {"type": "bitmap", "bitmap": mi.Bitmap(img), "raw": True,
                                                    "to_uv": T().scale([tile, tile, 1])}}

    black = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.0, 0.0, 0.0]}}
    if matte is not None:
        sc["env"] = {"type": "constant", "radiance": {"type": "rgb", "value": [1.0, 1.0, 1.0]}}
    if matte is None:
        d = np.array(light["dir_world"])
        tint = np.array(light["tint"])
        if light["soft"]:
            dist = light.get("dist", 30.0)  # lights.py's near lights set it; a far sphere otherwise
            rad = dist * np.tan(np.radians(light["soft_angle_deg"]) / 2)
            L = light["irradiance"] / (np.pi * (rad / dist) ** 2)
            sc["sun"] = {"type": "sphere", "center": (d * dist + tgt).tolist(), "radius": rad,
                         "emitter": {"type": "area", "radiance": {"type": "rgb", "value": (tint * L).tolist()}}}
        else:
            sc["sun"] = {"type": "directional", "direction": (-d).tolist(),
                         "irradiance": {"type": "rgb", "value": (tint * light["irradiance"]).tolist()}}
    if matte is None:
        sc["env"] = {"type": "constant", "radiance": {"type": "rgb", "value": (
            np.array(light["ambient_tint"]) * light["ambient_radiance"]).tolist()}}
    if matte != "object":
        sc["floor"] = {"type": "rectangle", "to_world": T().rotate([1, 0, 0], -90).scale([12, 12, 1]),
                       "bsdf": bsdf(desc["textures"]["floor"], desc["tile"]["floor"] * 3)}
        if desc["has_back"]:
            z = desc["wall_z"]
            sc["wall"] = {"type": "rectangle", "to_world": T().translate([0, 6, z]).scale([12, 6, 1]),
                          "bsdf": bsdf(desc["textures"]["wall"], desc["tile"]["wall"] * 3)}
        if desc["side"] != 0:
            x = desc["side"] * desc["side_x"]
            sc["side"] = {"type": "rectangle",
                          "to_world": T().translate([x, 6, 0]).rotate([0, 1, 0], -90 * desc["side"]).scale([12, 6, 1]),
                          "bsdf": bsdf(desc["textures"]["side"], desc["tile"]["wall"] * 3)}
    if with_object:
        M = G.rot_y(desc["obj_rot"]) @ G.scale(desc["obj_scale"], desc["obj_scale"], desc["obj_scale"])
        bsdfs = [bsdf(desc["textures"]["obj"][i], desc["tile"]["obj"]) for i in range(len(desc["parts"]))]
        add_parts(mi, sc, desc["parts"], M, bsdfs, tmpdir, "obj", "part")
    return sc


def add_parts(mi, sc, parts, M, bsdfs, tmpdir, key, ply):
    """An object's parts (object space, placed by `M`) as shapes `{key}{i}`
    of scene dict `sc`; meshes are written once to `{ply}{i}.ply` in `tmpdir`."""
    for i, p in enumerate(parts):
        b = bsdfs[i]
        if p["kind"] == "mesh":
            path = os.path.join(tmpdir, f"{ply}{i}.ply")
            if not os.path.exists(path):
                G.write_ply(path, p, M)
            b = {"type": "twosided", "bsdf": b} if p.get("two_sided") else b
            sc[f"{key}{i}"] = {"type": "ply", "filename": path, "bsdf": b, "face_normals": False}
        else:
            if p["kind"] == "cylinder":  # open tube: its inside is visible
                b = {"type": "twosided", "bsdf": b}
            sc[f"{key}{i}"] = {"type": p["kind"], "to_world": mi.ScalarTransform4f(M @ p["to_world"]), "bsdf": b}


def render(mi, d):
    img = np.array(mi.render(mi.load_dict(d)), dtype=np.float64)
    return img


def coverage(mi, desc, tmp, size, s0, extra=None):
    """Fraction of each pixel covered by geometry (the rest sees the sky);
    `extra` as in `render_scene`."""
    sc = build(mi, desc, tmp, None, True, "all", spp=32, size=size, aov=False, seed=s0 + 5)
    cv = render(mi, sc if extra is None else extra(mi, sc, desc, tmp, "all"))
    return np.clip(1.0 - cv[..., :3] @ LUM, 0, 1)


def shading(img, alb, cover):
    """Luminance of image / luminance of albedo where the pixel is all geometry
    (where the sky shows, the image has light the albedo has no part in)."""
    num = img[..., :3] @ LUM
    den = alb @ LUM
    valid = (den > 1e-3) & (cover > 0.999)
    s = np.where(valid, num / np.maximum(den, 1e-3), 0.0)
    return s.astype(np.float32), valid


def write_png(mi, path, arr, srgb=True):
    arr = np.ascontiguousarray(np.clip(arr, 0, 1).astype(np.float32))
    bmp = mi.Bitmap(arr)
    pf = mi.Bitmap.PixelFormat.Y if arr.ndim == 2 or arr.shape[-1] == 1 else mi.Bitmap.PixelFormat.RGB
    bmp.convert(pf, mi.Struct.Type.UInt8, srgb).write(path)


def light_meta(light, R, e):
    d = R @ np.array(light["dir_world"])  # camera space
    return {
        "direction_cam": d.tolist(),
        # true shading units of the written images: directional part E/pi, ambient = env radiance
        "strength": float(e * light["irradiance"] / np.pi),
        "ambient": float(e * light["ambient_radiance"]),
        "soft": light["soft"], "soft_angle_deg": light["soft_angle_deg"],
        "tint": light["tint"], "ambient_tint": light["ambient_tint"],
        "dir_world": light["dir_world"], "irradiance": light["irradiance"],
        "ambient_radiance": light["ambient_radiance"],
    }


def upgrade(mi, final, scene_id, size):
    """Scenes rendered before the geometry-coverage pass: add it, fix validity."""
    meta = json.load(open(os.path.join(final, "meta.json")))
    if meta.get("coverage"):
        return "skip"
    tmp = final + f".up{os.getpid()}"
    os.makedirs(tmp, exist_ok=True)
    try:
        desc = describe(scene_id)
        cover = coverage(mi, desc, tmp, size, scene_id * 8)
        z = dict(np.load(os.path.join(final, "truth.npz")))
        ok = cover > 0.999
        z["valid_a"] = z["valid_a"] & ok
        z["valid_b"] = z["valid_b"] & ok
        z["S_a"] = np.where(z["valid_a"], z["S_a"], 0).astype(np.float32)
        z["S_b"] = np.where(z["valid_b"], z["S_b"], 0).astype(np.float32)
        z["cover"] = cover.astype(np.float32)
        np.savez_compressed(os.path.join(tmp, "truth.npz"), **z)
        os.replace(os.path.join(tmp, "truth.npz"), os.path.join(final, "truth.npz"))
        meta["coverage"] = True
        with open(os.path.join(tmp, "meta.json"), "w") as fh:
            json.dump(meta, fh, indent=1)
        os.replace(os.path.join(tmp, "meta.json"), os.path.join(final, "meta.json"))
        return "upgraded (coverage)"
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def take_lock(final):
    """Claims the scene folder `final` for this process: the lock file's
    path, or None while a live worker holds it (the lock of a dead, killed
    worker is stale and taken over)."""
    lock = final + ".lock"
    try:
        pid = int(open(lock).read() or 0)
        os.kill(pid, 0)
    except (FileNotFoundError, ValueError):
        pass
    except ProcessLookupError:
        os.remove(lock)
    try:
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        os.write(fd, str(os.getpid()).encode())
        os.close(fd)
    except FileExistsError:
        return None
    return lock


def publish(tmp, final):
    """Drops the scene's meshes and moves the finished `tmp` folder to `final`."""
    for f in os.listdir(tmp):
        if f.endswith(".ply"):
            os.remove(os.path.join(tmp, f))
    shutil.rmtree(final, ignore_errors=True)
    os.rename(tmp, final)


def release(tmp, lock):
    """Removes what is left of `tmp` and the lock (after success or failure)."""
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        os.remove(lock)
    except FileNotFoundError:
        pass


def render_scene(mi, scene_id, out, spp, size, describe_fn=None, extra=None):
    """Scene `scene_id` into `out/s{id:05d}` (the module doc's files).
    `describe_fn(scene_id)` gives the scene (default: `describe`), and
    `extra(mi, sc, desc, tmp, matte)` may add shapes to every pass's scene
    dict (rooms.py's props), its meta going into meta.json's "extra"."""
    final = os.path.join(out, f"s{scene_id:05d}")
    if os.path.exists(os.path.join(final, "meta.json")):
        return upgrade(mi, final, scene_id, size) if describe_fn is None else "skip"
    os.makedirs(out, exist_ok=True)
    lock = take_lock(final)
    if lock is None:
        return "locked"
    tmp = final + f".tmp{os.getpid()}"
    try:
        t0 = time.time()
        shutil.rmtree(tmp, ignore_errors=True)
        os.makedirs(tmp)
        desc = (describe_fn or describe)(scene_id)

        def scene(light, with_object, matte=None, **kw):
            sc = build(mi, desc, tmp, light, with_object, matte, size=size, **kw)
            return sc if extra is None else extra(mi, sc, desc, tmp, matte)

        s0 = scene_id * 8
        ca = render(mi, scene(desc["la"], True, spp=spp, seed=s0 + 1))
        cb = render(mi, scene(desc["lb"], True, spp=spp, seed=s0 + 2))
        # The background only feeds the app's light fit: fewer samples do.
        bg = render(mi, scene(desc["la"], False, spp=max(16, spp // 3), aov=False, seed=s0 + 3))
        mk = render(mi, scene(None, True, "object", spp=32, aov=False, seed=s0 + 4))
        mask = np.clip(1.0 - mk[..., :3] @ LUM, 0, 1)
        cover = coverage(mi, desc, tmp, size, s0, extra)
        # ch: 0-2 rgb, 3-5 albedo, 6-8 normal, 9 depth
        A = ca[..., 3:6]
        Sa, va = shading(ca[..., :3], A, cover)
        Sb, vb = shading(cb[..., :3], cb[..., 3:6], cover)
        lum = ca[..., :3] @ LUM
        e = 0.8 / max(np.percentile(lum, 97), 1e-4)
        _, _, R = cam_frame(desc)
        N = ca[..., 6:9] @ R.T
        N /= np.linalg.norm(N, axis=-1, keepdims=True) + 1e-9
        write_png(mi, os.path.join(tmp, "bg.png"), bg[..., :3] * e)
        write_png(mi, os.path.join(tmp, "comp_a.png"), ca[..., :3] * e)
        write_png(mi, os.path.join(tmp, "comp_b.png"), cb[..., :3] * e)
        write_png(mi, os.path.join(tmp, "mask.png"), mask, srgb=False)
        np.savez_compressed(
            os.path.join(tmp, "truth.npz"),
            S_a=(Sa * e).astype(np.float32), S_b=(Sb * e).astype(np.float32), valid_a=va, valid_b=vb,
            A_a=A.astype(np.float32), A_b=cb[..., 3:6].astype(np.float32), N=N.astype(np.float16),
            D=ca[..., 9].astype(np.float32), mask=mask.astype(np.float32), cover=cover.astype(np.float32),
        )
        meta = {
            "id": scene_id, "kind": desc["kind"], "exposure": float(e), "size": list(size), "spp": spp,
            "light_a": light_meta(desc["la"], R, e), "light_b": light_meta(desc["lb"], R, e),
            "has_back_wall": desc["has_back"], "side_wall": desc["side"],
            "textures": {"floor": desc["textures"]["floor"][1], "obj": [t[1] for t in desc["textures"]["obj"]]},
            "mask_fraction": float(mask.mean()), "coverage": True, "seconds": time.time() - t0, "variant": mi.variant(),
        }
        if "extra_meta" in desc:
            meta["extra"] = desc["extra_meta"]
        with open(os.path.join(tmp, "meta.json"), "w") as fh:
            json.dump(meta, fh, indent=1)
        publish(tmp, final)
        return f"done {time.time() - t0:.1f}s {desc['kind']}"
    finally:
        release(tmp, lock)


def scene_parser(doc, out, start, count, spp, size):
    """The command line every renderer here shares (render.py, layers.py,
    lights.py): output folder, id range, quality, threads, Mitsuba variant,
    with the caller's defaults; the caller may add its own flags."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=out)
    ap.add_argument("--start", type=int, default=start)
    ap.add_argument("--count", type=int, default=count)
    ap.add_argument("--stride", type=int, default=1, help="render start, start+stride, ... (for several workers)")
    ap.add_argument("--spp", type=int, default=spp)
    ap.add_argument("--size", default=size)
    ap.add_argument("--threads", type=int, default=2, help=">= 2 (1 deadlocked Mitsuba's writer)")
    ap.add_argument("--variant", default=None)
    return ap


def render_ids(a, render_one):
    """Sets Mitsuba up from `a` (scene_parser's flags) and renders ids
    start, start+stride, ... with `render_one(mi, scene_id, size)`, one
    status line each. A scene that raises is reported and retried next run."""
    import drjit as dr
    import mitsuba as mi

    mi.set_variant(a.variant or pick_variant())
    dr.set_thread_count(max(2, a.threads))
    size = tuple(int(x) for x in a.size.split("x"))
    for sid in range(a.start, a.start + a.count * a.stride, a.stride):
        try:
            r = render_one(mi, sid, size)
        except Exception as ex:  # keep going; the scene is retried next run
            r = f"FAILED {ex!r}"
        print(f"scene {sid}: {r}", flush=True)


def main():
    a = scene_parser(__doc__, os.path.join(HERE, "..", "data", "render"), 0, 100, 64, "256x192").parse_args()
    render_ids(a, lambda mi, sid, size: render_scene(mi, sid, a.out, a.spp, size))


if __name__ == "__main__":
    main()
