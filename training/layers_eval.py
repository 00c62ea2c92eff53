#!/usr/bin/env python3
"""Held-out evaluation of the learned layers against the classical estimators, through the app.

Every figure comes from `relight harmonize --layers` (the pipeline a user
runs), with `--model normals=classical --model intrinsic=classical
--model depth=classical --model light=classical` ("classical": every
estimator classical; before 2026-12-23 the light slot was left at its
default, which since the light network became the default made
"classical" use the network's direction), with `--model depth=classical`
("previous": the previous default, learned normals and intrinsic layers with
the depth integrated from the normals; before the depth net, "previous" was
`--model intrinsic=classical`, as the intrinsic model card reports; the flags
$RELIGHT_EVAL_PREVIOUS replace it when set, e.g. "--reshade old.onnx" to
compare re-shaders on the learned layers; $RELIGHT_EVAL_PREVIOUS_BIN names
another build to run it with, e.g. the previous commit's for a new embedded
network, with RELIGHT_EVAL_PREVIOUS="" for its defaults) and with
the built-in learned networks ("learned", today's default);
nothing here was used for training or for any choice made on the "test"
split.

Scene sets:
  render  the re-shader's held-out renders (training/data/render, ids 9, 19,
          ... 299; "select" id % 20 == 9, "test" id % 20 == 19), with their
          object-less background and true lights: normals, light direction,
          and end-to-end composites.
  layers  held-out renders of the layers generator (training/data/layers_held,
          ids 90000+; "select" even ids, "test" odd), strongly coloured lights:
          normals only (no object-less background is rendered for them).

Per scene and estimator:
  object normals   median angle (degrees) inside the object (mask > 0.99, geometry seen),
                   from normals.png (the object crop at working size) against the truth;
  scene normals    median angle over the background layers (bg_normals.png) outside a
                   dilated object mask;
  light            angle between the fitted light direction (light.json) and the true one;
  albedo si-MSE    the object's albedo (albedo.exr, its crop) and the scene's (bg_albedo.exr)
                   against the true albedo, one least-squares scale for all three channels
                   (so a colour cast counts), geometry seen, albedo > 0.03 (layers set);
  albedo colour    angle (degrees) between the object's mean albedo RGB and the true one: the
                   colour cast the source light leaves in the albedo (layers set);
  shading si-MSE   the scene's RGB shading (bg_shading_rgb.exr) against image / true albedo,
                   one scale, unclipped pixels (layers set);
  depth error      the object crop's depth (depth.png) against the true disparity 1 / distance,
                   after the least-squares scale and shift over the selected pixels, as the
                   RMSE over the truth's standard deviation there (0 perfect, 1 no better than
                   a constant; a negative scale, i.e. near and far swapped, counts as 1 + ...):
                   inside the object ("depth_obj") and over the whole crop ("depth_crop")
                   (layers set);
  composite PSNR   the "x" composite (the object's pixels from comp_b, lit by B, on comp_a)
                   harmonized (shadow off), PSNR inside the object against comp_a, with the
                   estimated light ("est") and with the true light A typed in ("true": in the
                   decomposition's units, k = mean app shading / mean true shading outside the
                   object in its crop, as prepare.py makes the re-shader's targets), with the
                   shipped re-shader and without it ("_lamb": Lambertian shading only).

Usage: layers_eval.py [--split select|test|all] [--set render|layers|both] [--json F] [--strips DIR]
Needs a relight binary ($RELIGHT_BIN, else target/release/relight, else target/debug/relight).
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import subprocess
import sys
import tempfile

import numpy as np
from PIL import Image

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from prepare import crop_resample, linear_to_srgb, read_exr, relight_bin, scale_k, srgb_to_linear  # noqa: E402

BOXY = {"box", "boxes", "shelf", "table", "chair"}
# RELIGHT_EVAL_ESTIMATORS=previous,learned skips the classical runs (a
# quicker comparison of two networks; the classical figures do not change).
ESTIMATORS = tuple(os.environ.get("RELIGHT_EVAL_ESTIMATORS", "classical,previous,learned").split(","))
# Set by --layers-only: the render set's composites are skipped (layers, light only).
LAYERS_ONLY = False


def load_rgb(path):
    return np.asarray(Image.open(path).convert("RGB"), dtype=np.float64) / 255.0


def load_normals(path):
    n = load_rgb(path) * 2 - 1
    return n / (np.linalg.norm(n, axis=-1, keepdims=True) + 1e-9)


def resize_normals(n, w, h):
    """Box-filtered resize of a normal map (then renormalised)."""
    chans = [np.asarray(Image.fromarray(n[..., c].astype(np.float32), mode="F").resize((w, h), Image.BILINEAR))
             for c in range(3)]
    m = np.stack(chans, -1)
    return m / (np.linalg.norm(m, axis=-1, keepdims=True) + 1e-9)


def resize_plane(p, w, h):
    return np.asarray(Image.fromarray(p.astype(np.float32), mode="F").resize((w, h), Image.BILINEAR))


def angles(a, b):
    return np.degrees(np.arccos(np.clip((a * b).sum(-1), -1, 1)))


def dilate(m, r):
    out = m.copy()
    for _ in range(r):
        p = np.pad(out, 1)
        out = np.maximum.reduce([p[1:-1, 1:-1], p[:-2, 1:-1], p[2:, 1:-1], p[1:-1, :-2], p[1:-1, 2:]])
    return out


def harmonize(bin_, bg, comp, mask, out, layers, normals, light=None, reshade=True):
    # $RELIGHT_EVAL_PREVIOUS_BIN: another build for the "previous" run, for a
    # new embedded network (a model file in a slot is not the same: the
    # built-in normals net runs on the object only, a file on the scene too).
    if normals == "previous" and os.environ.get("RELIGHT_EVAL_PREVIOUS_BIN"):
        bin_ = os.environ["RELIGHT_EVAL_PREVIOUS_BIN"]
    cmd = [bin_, "harmonize", "--bg", bg, "--composite", comp, "--mask", mask, "--out", out,
           "--shadow", "off"]
    if layers:
        cmd += ["--layers", layers]
    if not reshade:
        cmd += ["--reshade", "none"]
    if normals == "classical":
        cmd += ["--model", "normals=classical", "--model", "intrinsic=classical", "--model", "depth=classical",
                "--model", "light=classical"]
    elif normals == "previous":
        # RELIGHT_EVAL_PREVIOUS replaces these flags when the previous default
        # differs elsewhere (e.g. "--reshade old.onnx" for a new re-shader).
        prev = os.environ.get("RELIGHT_EVAL_PREVIOUS")
        cmd += prev.split() if prev is not None else ["--model", "depth=classical"]
    else:
        # Extra flags for the learned run only (choices made on "select").
        cmd += os.environ.get("RELIGHT_EVAL_EXTRA", "").split()
    if light is not None:
        cmd += ["--light", ",".join(f"{v:.6f}" for v in light["direction_cam"]),
                "--strength", f"{light['strength']:.6f}", "--ambient", f"{light['ambient']:.6f}"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(r.stderr.strip()[-500:])


def normal_errors(layers, N, valid, mask):
    """(object median, scene median) angles for one run's layers."""
    info = json.load(open(os.path.join(layers, "layers.json")))
    c = info["crop"]
    obj = load_normals(os.path.join(layers, "normals.png"))
    h, w = obj.shape[:2]
    sl = (slice(c["y"], c["y"] + c["height"]), slice(c["x"], c["x"] + c["width"]))
    tn = resize_normals(N[sl], w, h)
    tv = resize_plane(valid[sl].astype(np.float32), w, h) > 0.999
    tm = resize_plane(mask[sl], w, h) > 0.99
    sel = tv & tm
    e_obj = float(np.median(angles(obj, tn)[sel])) if sel.sum() > 10 else float("nan")
    bgn = load_normals(os.path.join(layers, "bg_normals.png"))
    bh, bw = bgn.shape[:2]
    H, W = valid.shape
    away = dilate((mask > 0).astype(np.float64), max(2, W // 64)) == 0
    sel = (resize_plane((valid & away).astype(np.float32), bw, bh) > 0.999)
    e_scene = float(np.median(angles(bgn, resize_normals(N, bw, bh))[sel])) if sel.sum() > 10 else float("nan")
    est = np.array(info["light"]["direction"], dtype=np.float64)
    return e_obj, e_scene, est, obj


def si_mse(est, truth, sel):
    """Scale-invariant MSE over the selected pixels, one scale for every channel."""
    e, t = est[sel].astype(np.float64), truth[sel].astype(np.float64)
    if e.size < 30:
        return float("nan")
    k = (e * t).sum() / max((e * e).sum(), 1e-12)
    return float(((k * e - t) ** 2).mean())


def colour_angle(est, truth, sel):
    a, b = est[sel].reshape(-1, 3).mean(0), truth[sel].reshape(-1, 3).mean(0)
    return float(np.degrees(np.arccos(np.clip(a @ b / (np.linalg.norm(a) * np.linalg.norm(b) + 1e-12), -1, 1))))


def resize_rgb(img, w, h):
    return np.stack([resize_plane(img[..., c], w, h) for c in range(3)], -1)


def intrinsic_errors(layers, A, lin, valid, mask):
    """Albedo and shading errors of one run's layers against the truth (layers set)."""
    info = json.load(open(os.path.join(layers, "layers.json")))
    c = info["crop"]
    sl = (slice(c["y"], c["y"] + c["height"]), slice(c["x"], c["x"] + c["width"]))
    oa = read_exr(os.path.join(layers, "albedo.exr"))[..., :3]
    h, w = oa.shape[:2]
    ta = resize_rgb(A[sl], w, h)
    sel = (resize_plane(valid[sl].astype(np.float32), w, h) > 0.999) & (resize_plane(mask[sl], w, h) > 0.99) \
        & (ta.min(-1) > 0.03)
    out = {"albedo_obj": si_mse(oa, ta, sel), "albedo_colour": colour_angle(oa, ta, sel)}
    ba = read_exr(os.path.join(layers, "bg_albedo.exr"))[..., :3]
    bh, bw = ba.shape[:2]
    tb = resize_rgb(A, bw, bh)
    lb = resize_rgb(lin, bw, bh)
    selb = (resize_plane(valid.astype(np.float32), bw, bh) > 0.999) & (tb.min(-1) > 0.03) & (lb.max(-1) < 0.97)
    out["albedo_scene"] = si_mse(ba, tb, selb)
    bs = read_exr(os.path.join(layers, "bg_shading_rgb.exr"))[..., :3]
    out["shading_scene"] = si_mse(bs, lb / np.maximum(tb, 1e-3), selb)
    return out


def load_gray16(path):
    return np.asarray(Image.open(path), dtype=np.float64) / 65535.0


def depth_error(est, truth, sel):
    """Relative RMSE of `est` against `truth` after the LS scale and shift (module docs)."""
    e, t = est[sel], truth[sel]
    if e.size < 30 or t.std() < 1e-9:
        return float("nan")
    A = np.stack([e, np.ones_like(e)], 1)
    (k, c), *_ = np.linalg.lstsq(A, t, rcond=None)
    if k <= 0:  # near and far swapped: worse than a constant
        return float(1.0 + np.sqrt(((k * e + c - t) ** 2).mean()) / t.std())
    return float(np.sqrt(((k * e + c - t) ** 2).mean()) / t.std())


def depth_errors(layers, D, valid, mask):
    """(object, crop) depth errors of one run's layers (layers set)."""
    info = json.load(open(os.path.join(layers, "layers.json")))
    c = info["crop"]
    sl = (slice(c["y"], c["y"] + c["height"]), slice(c["x"], c["x"] + c["width"]))
    est = load_gray16(os.path.join(layers, "depth.png"))
    h, w = est.shape[:2]
    disp = np.where(valid, 1.0 / np.maximum(D, 1e-3), 0.0)
    td = resize_plane(disp[sl], w, h)
    tv = resize_plane(valid[sl].astype(np.float32), w, h) > 0.999
    tm = resize_plane(mask[sl], w, h) > 0.99
    return depth_error(est, td, tv & tm), depth_error(est, td, tv)


def psnr(a, b, sel):
    mse = float(((a - b) ** 2)[sel].mean())
    return 10 * np.log10(1.0 / max(mse, 1e-10))


def true_light_a(meta, z, mask, layers):
    """Light A of a render scene in the units of the decomposition a run wrote
    to `layers` (k = mean app shading / mean true shading outside the object
    in its crop, as prepare.py makes the re-shader's targets), or None when
    too few pixels qualify."""
    info = json.load(open(os.path.join(layers, "layers.json")))
    crop, size = info["crop"], info["working_size"]
    s_est = read_exr(os.path.join(layers, "shading.exr"))
    s_est = s_est[..., 0] if s_est.ndim == 3 else s_est
    s_true = mask * z["S_b"] + (1 - mask) * z["S_a"]
    v_true = z["valid_a"] & z["valid_b"]
    k = scale_k(s_est, crop_resample(s_true, crop, size),
                crop_resample(v_true.astype(np.float32), crop, size) > 0.999, crop_resample(mask, crop, size))
    la = meta["light_a"]
    return None if k is None else {"direction_cam": la["direction_cam"], "strength": k * la["strength"],
                                   "ambient": k * la["ambient"]}


def eval_render_scene(bin_, d, tmp, strips):
    meta = json.load(open(os.path.join(d, "meta.json")))
    z = np.load(os.path.join(d, "truth.npz"))
    N = z["N"].astype(np.float64)
    valid = z["cover"] > 0.999
    mask = np.asarray(Image.open(os.path.join(d, "mask.png")).convert("L"), dtype=np.float64) / 255
    comp_a, comp_b = load_rgb(os.path.join(d, "comp_a.png")), load_rgb(os.path.join(d, "comp_b.png"))
    a_ = mask[..., None]
    x = linear_to_srgb(a_ * srgb_to_linear(comp_b) + (1 - a_) * srgb_to_linear(comp_a))
    xp = os.path.join(tmp, "x.png")
    Image.fromarray((x * 255 + 0.5).astype(np.uint8)).save(xp)
    inside = mask > 0.99
    truth_dir = np.array(meta["light_a"]["direction_cam"])
    truth_dir /= np.linalg.norm(truth_dir)
    row = {"id": meta["id"], "kind": meta["kind"], "set": "render"}
    pics = [comp_a]
    for est in ESTIMATORS:
        lay = os.path.join(tmp, f"lay_{est}")
        out = os.path.join(tmp, f"out_{est}.png")
        harmonize(bin_, os.path.join(d, "bg.png"), os.path.join(d, "comp_a.png"), os.path.join(d, "mask.png"),
                  out, lay, est, reshade=False)
        e_obj, e_scene, l_est, _ = normal_errors(lay, N, valid, mask)
        row[f"obj_{est}"], row[f"scene_{est}"] = e_obj, e_scene
        row[f"light_{est}"] = float(np.degrees(np.arccos(np.clip(
            l_est @ truth_dir / (np.linalg.norm(l_est) + 1e-9), -1, 1))))
        row[f"light_dir_{est}"] = (l_est / (np.linalg.norm(l_est) + 1e-9)).tolist()
        if LAYERS_ONLY:
            continue
        # The true light A in the decomposition's units (prepare.py's k: the
        # app's shading over the true one, outside the object in its crop).
        xl = os.path.join(tmp, f"xl_{est}")
        harmonize(bin_, os.path.join(d, "bg.png"), xp, os.path.join(d, "mask.png"), os.path.join(tmp, "xl.png"),
                  xl, est)
        true_light = true_light_a(meta, z, mask, xl)
        for mode, light, resh in (("est", None, True), ("true", true_light, True),
                                  ("est_lamb", None, False), ("true_lamb", true_light, False)):
            if mode.startswith("true") and light is None:
                row[f"psnr_{mode}_{est}"] = float("nan")
                continue
            o = os.path.join(tmp, f"x_{est}_{mode}.png")
            harmonize(bin_, os.path.join(d, "bg.png"), xp, os.path.join(d, "mask.png"), o, None, est, light,
                      reshade=resh)
            img = load_rgb(o)
            row[f"psnr_{mode}_{est}"] = psnr(img, comp_a, inside)
            if mode == "est":
                pics.append(img)
    row["psnr_input"] = psnr(x, comp_a, inside)
    if strips:
        Image.fromarray((np.clip(np.concatenate([x] + pics, 1), 0, 1) * 255 + 0.5).astype(np.uint8)).save(
            os.path.join(strips, f"s{meta['id']:05d}.png"))
    return row


def eval_layers_scene(bin_, d, tmp, strips):
    meta = json.load(open(os.path.join(d, "meta.json")))
    z = np.load(os.path.join(d, "truth.npz"))
    N = z["N"].astype(np.float64)
    valid = z["valid"]
    mask = z["mask"].astype(np.float64) / 255
    lin = z["img_a"].astype(np.float64)
    e = 0.8 / max(np.percentile(lin @ [0.2126, 0.7152, 0.0722], 97), 1e-4)
    comp = linear_to_srgb(np.clip(lin * e, 0, 1))
    cp, mp = os.path.join(tmp, "comp.png"), os.path.join(tmp, "mask.png")
    Image.fromarray((comp * 255 + 0.5).astype(np.uint8)).save(cp)
    Image.fromarray((mask * 255 + 0.5).astype(np.uint8)).save(mp)
    row = {"id": meta["id"], "kind": meta["kind"], "set": "layers"}
    pics = []
    A = z["A"].astype(np.float64)
    lin_app = srgb_to_linear(load_rgb(cp))
    for est in ESTIMATORS:
        lay = os.path.join(tmp, f"lay_{est}")
        harmonize(bin_, cp, cp, mp, os.path.join(tmp, "o.png"), lay, est, reshade=False)
        e_obj, e_scene, _, obj = normal_errors(lay, N, valid, mask)
        row[f"obj_{est}"], row[f"scene_{est}"] = e_obj, e_scene
        for k, v in intrinsic_errors(lay, A, lin_app, valid, mask).items():
            row[f"{k}_{est}"] = v
        row[f"depth_obj_{est}"], row[f"depth_crop_{est}"] = depth_errors(lay, z["D"].astype(np.float64), valid,
                                                                          mask)
        pics.append((obj + 1) / 2)
    if strips:
        info = json.load(open(os.path.join(tmp, "lay_learned", "layers.json")))
        c = info["crop"]
        h, w = pics[0].shape[:2]
        crop = comp[c["y"]:c["y"] + c["height"], c["x"]:c["x"] + c["width"]]
        crop = np.asarray(Image.fromarray((crop * 255).astype(np.uint8)).resize((w, h))) / 255
        tn = (resize_normals(N[c["y"]:c["y"] + c["height"], c["x"]:c["x"] + c["width"]], w, h) + 1) / 2
        Image.fromarray((np.clip(np.concatenate([crop] + pics + [tn], 1), 0, 1) * 255 + 0.5).astype(np.uint8)).save(
            os.path.join(strips, f"l{meta['id']:05d}.png"))
        # Depth: crop, each estimator's depth.png, the true disparity (each stretched to [0,1]).
        disp = np.where(valid, 1.0 / np.maximum(z["D"].astype(np.float64), 1e-3), 0.0)
        td = resize_plane(disp[c["y"]:c["y"] + c["height"], c["x"]:c["x"] + c["width"]], w, h)
        tv = resize_plane(valid[c["y"]:c["y"] + c["height"], c["x"]:c["x"] + c["width"]].astype(np.float32), w, h)
        lo, hi = td[tv > 0.999].min(initial=0), td[tv > 0.999].max(initial=1)
        td = np.clip((td - lo) / max(hi - lo, 1e-9), 0, 1)
        deps = [load_gray16(os.path.join(tmp, f"lay_{e}", "depth.png")) for e in ESTIMATORS]
        row_d = [crop] + [np.repeat(np.asarray(Image.fromarray(d.astype(np.float32), mode="F").resize((w, h)))
                                    [..., None], 3, -1) for d in deps] + [np.repeat(td[..., None], 3, -1)]
        Image.fromarray((np.clip(np.concatenate(row_d, 1), 0, 1) * 255 + 0.5).astype(np.uint8)).save(
            os.path.join(strips, f"d{meta['id']:05d}.png"))
    return row


def split_of(set_, sid):
    if set_ == "render":
        return "select" if sid % 20 == 9 else "test"
    return "select" if sid % 2 == 0 else "test"


def summarize(rows):
    out = {}
    med = lambda k, rs: float(np.nanmedian([r[k] for r in rs])) if rs and k in rs[0] else None
    mean = lambda k, rs: float(np.nanmean([r[k] for r in rs])) if rs and k in rs[0] else None
    groups = {"all": rows, "boxy": [r for r in rows if r["kind"] in BOXY],
              "round": [r for r in rows if r["kind"] not in BOXY]}
    for g, rs in groups.items():
        if not rs:
            continue
        s = {"scenes": len(rs)}
        for est in ESTIMATORS:
            s[f"obj_median_{est}"] = med(f"obj_{est}", rs)
            s[f"scene_median_{est}"] = med(f"scene_{est}", rs)
        rl = [r for r in rs if r["set"] == "layers"]
        if rl:
            for est in ESTIMATORS:
                for k in ("albedo_obj", "albedo_scene", "shading_scene"):
                    s[f"{k}_mean_{est}"] = mean(f"{k}_{est}", rl)
                for k in ("depth_obj", "depth_crop"):
                    s[f"{k}_median_{est}"] = med(f"{k}_{est}", rl)
                s[f"albedo_colour_median_{est}"] = med(f"albedo_colour_{est}", rl)
        rr = [r for r in rs if r["set"] == "render"]
        if rr:
            for est in ESTIMATORS:
                s[f"light_median_{est}"] = med(f"light_{est}", rr)
                for mode in ("est", "true", "est_lamb", "true_lamb"):
                    s[f"psnr_{mode}_{est}"] = mean(f"psnr_{mode}_{est}", rr)
            s["psnr_input"] = mean("psnr_input", rr)
        out[g] = s
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--split", default="select", choices=["select", "test", "all"])
    ap.add_argument("--set", default="both", choices=["render", "layers", "both"])
    ap.add_argument("--render-data", default=os.path.join(HERE, "data", "render"))
    ap.add_argument("--layers-data", default=os.path.join(HERE, "data", "layers_held"))
    ap.add_argument("--json")
    ap.add_argument("--strips")
    ap.add_argument("--limit", type=int, default=None, help="at most this many scenes per set (a quick check)")
    ap.add_argument("--layers-only", action="store_true",
                    help="render set: the layers and the light only, no composites (a quicker check)")
    a = ap.parse_args()
    global LAYERS_ONLY
    LAYERS_ONLY = a.layers_only
    bin_ = relight_bin()
    if a.strips:
        os.makedirs(a.strips, exist_ok=True)
    jobs = []
    if a.set in ("render", "both") and os.path.isdir(a.render_data):
        jobs += [("render", os.path.join(a.render_data, f)) for f in sorted(os.listdir(a.render_data))
                 if f.startswith("s") and int(f[1:6]) % 10 == 9]
    if a.set in ("layers", "both") and os.path.isdir(a.layers_data):
        jobs += [("layers", os.path.join(a.layers_data, f)) for f in sorted(os.listdir(a.layers_data))
                 if f.startswith("l") and "." not in f]
    rows, per_set = [], {}
    for set_, d in jobs:
        if not os.path.exists(os.path.join(d, "meta.json")):
            continue
        sid = int(os.path.basename(d)[1:6])
        if a.split != "all" and split_of(set_, sid) != a.split:
            continue
        if a.limit is not None and per_set.get(set_, 0) >= a.limit:
            continue
        per_set[set_] = per_set.get(set_, 0) + 1
        with tempfile.TemporaryDirectory() as tmp:
            try:
                f = eval_render_scene if set_ == "render" else eval_layers_scene
                r = f(bin_, d, tmp, a.strips)
            except RuntimeError as e:
                print(f"{os.path.basename(d)}: relight failed: {e}", file=sys.stderr)
                continue
        rows.append(r)
        r = collections.defaultdict(lambda: float("nan"), r)  # estimators left out print as nan
        extra = ""
        if set_ == "layers":
            extra = (f"  albedo colour {r['albedo_colour_previous']:5.1f} -> {r['albedo_colour_learned']:5.1f}"
                     f"  albedo si-MSE obj {r['albedo_obj_previous']:.4f} -> {r['albedo_obj_learned']:.4f}"
                     f"  scene shading {r['shading_scene_previous']:.4f} -> {r['shading_scene_learned']:.4f}"
                     f"  depth obj {r['depth_obj_previous']:.3f} -> {r['depth_obj_learned']:.3f}"
                     f" crop {r['depth_crop_previous']:.3f} -> {r['depth_crop_learned']:.3f}")
        if set_ == "render":
            extra = f" light {r['light_previous']:5.1f} -> {r['light_learned']:5.1f}"
            if not LAYERS_ONLY:
                extra += (f"  psnr est {r['psnr_est_previous']:5.2f} -> {r['psnr_est_learned']:5.2f}"
                          f"  true {r['psnr_true_previous']:5.2f} -> {r['psnr_true_learned']:5.2f}")
        print(f"{os.path.basename(d)} {r['kind']:8s} object {r['obj_previous']:5.1f} -> {r['obj_learned']:5.1f}"
              f"  scene {r['scene_previous']:5.1f} -> {r['scene_learned']:5.1f}{extra} (previous -> learned)",
              flush=True)
    if not rows:
        sys.exit("no scenes evaluated")
    summary = {"split": a.split, "set": a.set, **summarize(rows)}
    print(json.dumps(summary, indent=1))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump({"summary": summary, "scenes": rows}, fh, indent=1)


if __name__ == "__main__":
    main()
