#!/usr/bin/env python3
"""Turns rendered scenes into (input, target) training samples through the app.

For every rendered scene (training/render/render.py) up to three samples:

  a  composite = comp_a (object and scene under light A), light estimated by the
     app from bg (light A)                       -> target: true shading under A
  b  composite = comp_a, light overridden with light B expressed in the
     decomposition's units (the user dragged the light) -> target: shading under B
  x  composite = comp_a with the object's pixels taken from comp_b (the object
     was photographed under another light: the real compositing case), light
     estimated from bg                          -> target: true shading under A

Inputs come from `relight harmonize --layers` (its `reshade_input.npy` is exactly
what the app feeds the network), so training and inference cannot drift. With
a `relight` build older than that layer, the same nine channels are rebuilt
from the layer files (encode_from_layers; recorded as input_source).

Units. The app's decomposition fixes its own albedo/shading scale. We take
k = mean(S_est) / mean(S_true) over the crop's valid pixels outside the object
(S_est: the app's shading.exr of that composite; S_true: the rendered shading
of that same composite, cropped/resampled like the layers; the convention of
the app's own match_light_scale), and express the target as
k * S_true(target light) and the override light B as
(direction_B, strength = k * s_B, ambient = k * c_B), with s_B, c_B the true
directional/ambient shading of light B (render.py's meta.json).

Each sample is stored as training/data/samples/{train,val}/sNNNNN_V.npz with
input [9,H,W], target [1,H,W] (= 1/(1+k S_true)), albedo [3,H,W] (the app's),
valid [1,H,W] (target defined), k, and meta. Scenes with id % 10 == 9 are the
held-out validation scenes (never trained on).

Scenes of the learned layers' renderer (render/layers.py: `lNNNNN` folders, one
image per light with the object in place, no object-free background) are
taken too (layers_scene: the background is the first image with the object
filled in), so the re-shader can train on the layers data.

Usage: prepare.py [--follow] [--renders DIR] [--out DIR] [--split auto|train|val]
       (resumable; --follow keeps polling for new renders)
Binary: $RELIGHT_BIN, else target/release/relight, else target/debug/relight.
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
ROOT = os.path.dirname(HERE)
VARIANTS = ("a", "b", "x")
# The shared photos (not the project's; never copied into it).
EXAMPLES = os.path.join(ROOT, "..", "shared", "examples")


def example_jobs():
    """(name, relight arguments without --out) for every shared composite:
    each foreground on each background (`compose`, default placement), then
    the shared composites (`harmonize`)."""
    import glob

    jobs = []
    for bg in sorted(glob.glob(os.path.join(EXAMPLES, "backgrounds", "*"))):
        for fg in sorted(glob.glob(os.path.join(EXAMPLES, "foregrounds", "*"))):
            name = f"{os.path.splitext(os.path.basename(bg))[0]}+{os.path.basename(fg)}"
            jobs.append((name, ["compose", "--bg", bg, "--fg", os.path.join(fg, "image.png"),
                                "--mask", os.path.join(fg, "mask.png")]))
    for d in sorted(glob.glob(os.path.join(EXAMPLES, "composites", "*"))):
        bg = glob.glob(os.path.join(d, "bg.*"))[0]
        jobs.append((os.path.basename(d), ["harmonize", "--bg", bg, "--composite", os.path.join(d, "composite.png"),
                                           "--mask", os.path.join(d, "mask.png")]))
    return jobs


def is_val(scene_id: int) -> bool:
    return scene_id % 10 == 9


def relight_bin():
    env = os.environ.get("RELIGHT_BIN")
    if env:
        return env
    for p in ("target/release/relight", "target/debug/relight"):
        q = os.path.join(ROOT, p)
        if os.path.exists(q):
            return q
    sys.exit("no relight binary: set RELIGHT_BIN or build target/{release,debug}/relight")


# ------------------------------------------------------------------ image io
def srgb_to_linear(x):
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(x):
    x = np.clip(x, 0, 1)
    return np.where(x <= 0.0031308, x * 12.92, 1.055 * x ** (1 / 2.4) - 0.055)


_mi = None


def mi():
    global _mi
    if _mi is None:
        import mitsuba

        mitsuba.set_variant("scalar_rgb")
        _mi = mitsuba
    return _mi


def read_png(path):
    """8/16-bit PNG as float [0,1], stored values as they are (Mitsuba flags
    8-bit PNGs as sRGB and would linearise them on conversion)."""
    raw = np.array(mi().Bitmap(path))
    scale = 65535.0 if raw.dtype == np.uint16 else 255.0
    return raw.astype(np.float32) / scale


def write_png_srgb(path, lin):
    m = mi()
    x = np.ascontiguousarray(np.round(linear_to_srgb(lin) * 255) / 255, dtype=np.float32)
    m.Bitmap(x).convert(m.Bitmap.PixelFormat.RGB, m.Struct.Type.UInt8, False).write(path)


def read_exr(path):
    return np.array(mi().Bitmap(path), dtype=np.float32)


def crop_resample(img, crop, size):
    """img [H,W] or [H,W,C] -> the crop rect resampled to size (w,h), area/bilinear."""
    x, y, w, h = crop["x"], crop["y"], crop["width"], crop["height"]
    c = img[y:y + h, x:x + w]
    if (w, h) == tuple(size):
        return c
    import torch
    import torch.nn.functional as F

    t = torch.from_numpy(np.ascontiguousarray(c, dtype=np.float32))
    t = t[None, None] if t.ndim == 2 else t.permute(2, 0, 1)[None]
    mode = "area" if size[0] <= w else "bilinear"
    kw = {} if mode == "area" else {"align_corners": False}
    r = F.interpolate(t, size=(size[1], size[0]), mode=mode, **kw)[0]
    return (r[0] if img.ndim == 2 else r.permute(1, 2, 0)).numpy()


# ------------------------------------------------------------------ one sample
def harmonize(binary, bg, comp, mask, layers, light=None, timeout=600):
    out = layers.rstrip("/") + "_out.png"
    cmd = [binary, "harmonize", "--bg", bg, "--composite", comp, "--mask", mask, "--out", out,
           "--layers", layers, "--no-albedo", "--reshade", "none"]
    if light is not None:
        d, s, c = light
        cmd += ["--light", ",".join(f"{v:.6f}" for v in d), "--strength", f"{s:.6f}", "--ambient", f"{c:.6f}"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    if r.returncode != 0:
        raise RuntimeError(f"relight failed ({r.returncode}): {r.stderr.strip()[:300]}")


def encode_from_layers(layers):
    """src/reshade.rs::encode_input rebuilt from the layer files, for `relight`
    builds older than the reshade_input.npy layer: the float EXRs (albedo,
    Lambertian) are exact, mask/normals/depth are 16-bit PNGs (<= 1/65535 off)."""
    def png(n):
        p = read_png(os.path.join(layers, n))
        return p[..., 0] if p.ndim == 3 and n != "normals.png" else p

    m = png("mask.png")
    alb = read_exr(os.path.join(layers, "albedo.exr"))[..., :3]
    lam = read_exr(os.path.join(layers, "lambertian.exr"))[..., 0]
    nrm = png("normals.png")[..., :3]
    dep = png("depth.png")
    x = np.concatenate([
        np.clip(m, 0, 1)[None],
        np.maximum(alb * lam[..., None], 0).transpose(2, 0, 1),
        (1 / (1 + np.maximum(lam, 0)))[None],
        nrm.transpose(2, 0, 1),
        np.clip(dep, 0, 1)[None],
    ])
    return x.astype(np.float32)


def reshade_input(layers):
    p = os.path.join(layers, "reshade_input.npy")
    if os.path.exists(p):
        return np.load(p)[0].astype(np.float32), "reshade_input.npy"
    return encode_from_layers(layers), "layers-fallback"


def scale_k(s_est, s_true, valid, mask):
    """k = mean(S_est) / mean(S_true) over the crop's valid pixels outside the
    object: the same convention the app uses to put its estimated light into the
    composite's shading units (src/pipeline.rs match_light_scale), so the
    Lambertian input and the target share units. (A median of per-pixel ratios
    was tried first: the classical Retinex shading compresses contrast, so that
    median sits far below the mean ratio, and the Lambertian input then looked
    ~2x too bright against the target for reasons that are only the unit choice.)"""
    ok = valid & (mask <= 0.0) & (s_true > 1e-3) & np.isfinite(s_est)
    if ok.sum() < 50:
        ok = valid & (s_true > 1e-3) & np.isfinite(s_est)
    if ok.sum() < 50:
        return None
    return float(s_est[ok].sum() / s_true[ok].sum())


LUM = np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)


def push_pull_fill(img, hole):
    """img [H,W,C] with the `hole` pixels replaced by a smooth fill from the
    rest (push-pull: mask-weighted 2x2 averages down to 1 px, then back up,
    each level blending its known average over the coarser fill by the
    fraction of known pixels)."""
    import torch
    import torch.nn.functional as F

    w = torch.from_numpy((~hole).astype(np.float32))[None, None]
    t = torch.from_numpy(np.ascontiguousarray(img, dtype=np.float32)).permute(2, 0, 1)[None] * w
    pyr = [(t, w)]
    while min(pyr[-1][1].shape[-2:]) > 1:
        t, w = (F.avg_pool2d(q, 2, ceil_mode=True) for q in pyr[-1])
        pyr.append((t, w))
    t, w = pyr[-1]
    fill = t / w.clamp(min=1e-6)
    for t, w in reversed(pyr[:-1]):
        up = F.interpolate(fill, size=t.shape[-2:], mode="bilinear", align_corners=False)
        fill = torch.where(w > 0, t / w.clamp(min=1e-6), up) * w + up * (1 - w)
    out = fill[0].permute(1, 2, 0).numpy()
    return np.where(hole[..., None], out, img).astype(np.float32)


def layers_scene(scene_dir, tmp):
    """A scene of render/layers.py (one image per light, object in place,
    linear, exposure 1) as the files and truth of a render.py scene: the
    images exposed like render.py (97th luminance percentile of the first to
    0.8) and written as sRGB PNGs; the background is the first image with the
    object (its mask dilated by 3 px) filled by push-pull, since these scenes
    have no object-free render (its cast shadow stays, as the object was
    there when the light was fitted); shading = luminance(image) /
    luminance(albedo) times the exposure, as render.py's; light strengths and
    ambients times the exposure."""
    z = np.load(os.path.join(scene_dir, "truth.npz"))
    meta = json.load(open(os.path.join(scene_dir, "meta.json")))
    ia, ib = z["img_a"].astype(np.float32), z["img_b"].astype(np.float32)
    a = z["mask"].astype(np.float32) / 255.0
    alb = z["A"].astype(np.float32)
    la = np.maximum(alb @ LUM, 0)
    ok = z["valid"] & (la > 1e-3)
    e = 0.8 / max(float(np.percentile(ia @ LUM, 97)), 1e-4)
    import torch
    import torch.nn.functional as F

    hole = F.max_pool2d(torch.from_numpy((a > 0.01).astype(np.float32))[None, None], 7, 1, 3)[0, 0].numpy() > 0
    files = {n: os.path.join(tmp, n + ".png") for n in ("bg", "comp_a", "comp_b", "mask")}
    write_png_srgb(files["bg"], push_pull_fill(ia, hole) * e)
    write_png_srgb(files["comp_a"], ia * e)
    write_png_srgb(files["comp_b"], ib * e)
    m = mi()
    mk = np.ascontiguousarray(np.repeat(a[..., None], 3, axis=-1), dtype=np.float32)
    m.Bitmap(mk).convert(m.Bitmap.PixelFormat.RGB, m.Struct.Type.UInt8, False).write(files["mask"])

    def shading(img):
        return np.where(ok, e * (img @ LUM) / np.maximum(la, 1e-3), 0.0).astype(np.float32)

    truth = {"mask": a, "S_a": shading(ia), "S_b": shading(ib), "valid_a": ok, "valid_b": ok}
    for k in ("light_a", "light_b"):
        meta[k] = dict(meta[k], strength=e * meta[k]["strength"], ambient=e * meta[k]["ambient"])
    meta["exposure"] = e
    return files, truth, meta


def render_scene(scene_dir):
    """A render.py scene as it is on disk."""
    files = {n: os.path.join(scene_dir, n + ".png") for n in ("bg", "comp_a", "comp_b", "mask")}
    return files, np.load(os.path.join(scene_dir, "truth.npz")), json.load(open(os.path.join(scene_dir, "meta.json")))


def load_scene(scene_dir, tmp):
    """(files, truth, meta) of a scene folder: a layers scene's files are
    written once into `tmp` (shared by its variants), a render's are read
    where they are."""
    if os.path.basename(scene_dir.rstrip("/")).startswith("l"):
        os.makedirs(tmp, exist_ok=True)
        return layers_scene(scene_dir, tmp)
    return render_scene(scene_dir)


def make_sample(binary, sid, scene, variant, out_path, tmp_root):
    files, truth, meta = scene
    tmp = os.path.join(tmp_root, f"s{sid:05d}_{variant}.{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    os.makedirs(tmp)
    try:
        bg, mask, comp = files["bg"], files["mask"], files["comp_a"]
        a = truth["mask"]
        s_true_comp = truth["S_a"]
        valid_comp = truth["valid_a"]
        if variant == "x":
            ca = srgb_to_linear(read_png(comp))
            cb = srgb_to_linear(read_png(files["comp_b"]))
            comp = os.path.join(tmp, "composite.png")
            write_png_srgb(comp, a[..., None] * cb + (1 - a[..., None]) * ca)
            s_true_comp = a * truth["S_b"] + (1 - a) * truth["S_a"]
            valid_comp = truth["valid_a"] & truth["valid_b"]
        layers = os.path.join(tmp, "layers")
        # The first pass (estimated light) gives k; variant b needs k for its light.
        harmonize(binary, bg, comp, mask, layers)
        info = json.load(open(os.path.join(layers, "layers.json")))
        crop, size = info["crop"], info["working_size"]
        s_est = read_exr(os.path.join(layers, "shading.exr"))
        s_est = s_est[..., 0] if s_est.ndim == 3 else s_est
        st = crop_resample(s_true_comp, crop, size)
        vt = crop_resample(valid_comp.astype(np.float32), crop, size) > 0.999
        mk = crop_resample(a, crop, size)
        k = scale_k(s_est, st, vt, mk)
        if k is None:
            raise RuntimeError("too few valid pixels for the scale")
        target_s, target_valid = truth["S_a"], truth["valid_a"]
        light_used = json.load(open(os.path.join(layers, "light.json")))
        if variant == "b":
            lb = meta["light_b"]
            light = (lb["direction_cam"], k * lb["strength"], k * lb["ambient"])
            shutil.rmtree(layers)
            harmonize(binary, bg, comp, mask, layers, light=light)
            info2 = json.load(open(os.path.join(layers, "layers.json")))
            assert info2["crop"] == crop and info2["working_size"] == size
            target_s, target_valid = truth["S_b"], truth["valid_b"]
            light_used = json.load(open(os.path.join(layers, "light.json")))
        x, source = reshade_input(layers)  # [9,H,W]
        alb = read_exr(os.path.join(layers, "albedo.exr"))[..., :3].transpose(2, 0, 1)
        ts = k * crop_resample(target_s, crop, size)
        tv = (crop_resample(target_valid.astype(np.float32), crop, size) > 0.999) & np.isfinite(ts)
        ts = np.where(tv, ts, 0.0)
        tgt = (1.0 / (1.0 + np.maximum(ts, 0.0))).astype(np.float32)[None]
        assert x.shape[1:] == tgt.shape[1:], (x.shape, tgt.shape)
        lt = meta["light_a" if variant != "b" else "light_b"]
        true_light = {"direction": lt["direction_cam"], "strength": k * lt["strength"], "ambient": k * lt["ambient"]}
        np.savez_compressed(
            out_path + ".tmp.npz", input=x, target=tgt, albedo=alb.astype(np.float32), valid=tv[None],
            k=np.float32(k), scene=np.int32(sid), variant=variant,
            meta=json.dumps({"input_source": source, "crop": crop, "working_size": size, "light_used": light_used,
                             "true_light_decomp_units": true_light, "kind": meta["kind"]}),
        )
        os.replace(out_path + ".tmp.npz", out_path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--renders", default=os.path.join(HERE, "data", "render"))
    ap.add_argument("--out", default=os.path.join(HERE, "data", "samples"))
    ap.add_argument("--follow", action="store_true", help="keep polling for new renders")
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--split", choices=("auto", "train", "val"), default="auto",
                    help="where the samples go: auto = val for scene id %% 10 == 9, else train")
    a = ap.parse_args()
    binary = relight_bin()
    tmp_root = os.path.join(HERE, "data", "prep_tmp")
    for d in ("train", "val"):
        os.makedirs(os.path.join(a.out, d), exist_ok=True)
    os.makedirs(tmp_root, exist_ok=True)
    failed = set()
    while True:
        did = 0
        scenes = sorted(s for s in os.listdir(a.renders) if s[:1] in ("s", "l") and "." not in s
                        and os.path.exists(os.path.join(a.renders, s, "meta.json")))
        for s in scenes:
            sid = int(s[1:])
            split = a.split if a.split != "auto" else ("val" if is_val(sid) else "train")
            todo = [(v, os.path.join(a.out, split, f"{s}_{v}.npz")) for v in a.variants.split(",")]
            todo = [(v, out) for v, out in todo if not os.path.exists(out) and (s, v) not in failed]
            if not todo:
                continue
            scene_tmp = os.path.join(tmp_root, f"{s}.scene.{os.getpid()}")
            try:
                scene = load_scene(os.path.join(a.renders, s), scene_tmp)
            except Exception as ex:
                failed.update((s, v) for v, _ in todo)
                print(f"{s}: FAILED {ex}", flush=True)
                continue
            for v, out in todo:
                t0 = time.time()
                try:
                    make_sample(binary, sid, scene, v, out, tmp_root)
                    print(f"{s}_{v}: ok {time.time() - t0:.1f}s", flush=True)
                    did += 1
                except Exception as ex:
                    failed.add((s, v))
                    print(f"{s}_{v}: FAILED {ex}", flush=True)
            shutil.rmtree(scene_tmp, ignore_errors=True)
        if not a.follow:
            break
        if did == 0:
            time.sleep(30)


if __name__ == "__main__":
    main()
