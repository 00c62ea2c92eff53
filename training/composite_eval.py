#!/usr/bin/env python3
"""Held-out end-to-end composites under variants of `relight harmonize`'s flags,
with and without a camera difference between the object's photo and the scene.

The composite is layers_eval.py's "x": the object's pixels from comp_b (lit by
light B) pasted on comp_a; the target is comp_a (the same object lit by A in
that scene). Every variant runs twice:

  plain   x as is: the object shares the scene's camera, so the right albedo
          edit is none, and any edit that moves the object's colour costs PSNR;
  camera  the object's linear pixels get a seeded random camera change first
          (exposure 2^U(-0.75, 0.75), white balance: red and blue gains
          exp(U(-0.2, 0.2)) at unit luminance, a 1/U(0.9, 1.1) gamma on
          the object's values relative to their mean), as when the object
          is cut from another photo; a harmonizer that corrects camera
          differences wins back what this costs.

Each with the estimated light ("est") and with the true light A typed in
("true", in the decomposition's units, layers_eval.py's k). Figures inside the
object (mask > 0.99) against comp_a: PSNR, and the PSNR after the best
per-channel gain ("gain-free": what is left when level and colour are
forgiven, i.e. the shading's shape), mean over scenes; the output's mean
linear luminance over the target's ("level"), and the decomposition's
"albedo_level" (the object's albedo over the truth, relative to the same
ratio around it in the crop), as medians and median factors off.

Usage: composite_eval.py --split select|test [--set render|rooms] [--variant NAME='FLAGS' ...] [--json F]
Default variants: default (no flags), no-albedo (--no-albedo), half (--albedo-strength 0.25).
Needs a relight binary ($RELIGHT_BIN, else target/release/relight) and the
held-out renders (training/run.sh render-held-out; for --set rooms,
render-rooms-held-out: furnished rooms, half of them lit by a lamp, where a
light estimate that reads props and lamps can show what it gains).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import tempfile

import numpy as np
from PIL import Image

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from layers_eval import load_rgb, psnr, split_of, true_light_a  # noqa: E402
from prepare import crop_resample, linear_to_srgb, read_exr, relight_bin, srgb_to_linear  # noqa: E402

LUM = np.array([0.2126, 0.7152, 0.0722])


def camera_change(lin, mask, sid):
    """The seeded camera change of the module doc, applied to the object's
    linear pixels only (mask-blended, like the paste)."""
    rng = np.random.default_rng([20261221, sid])
    gain = 2.0 ** rng.uniform(-0.75, 0.75)
    wb = np.array([np.exp(rng.uniform(-0.2, 0.2)), 1.0, np.exp(rng.uniform(-0.2, 0.2))])
    wb /= wb @ LUM
    gamma = 1.0 / rng.uniform(0.9, 1.1)
    inside = mask > 0.5
    m = max(float((lin[inside] @ LUM).mean()), 1e-4)
    changed = np.clip(m * (lin / m) ** gamma * wb * gain, 0, 1)
    a = mask[..., None]
    return a * changed + (1 - a) * lin, {"gain": gain, "wb": wb.tolist(), "gamma": gamma}


def run(bin_, bg, comp, mask, out, flags, light=None, layers=None, light_json=None):
    cmd = [bin_, "harmonize", "--bg", bg, "--composite", comp, "--mask", mask, "--out", out, "--shadow", "off"]
    cmd += flags
    if layers:
        cmd += ["--layers", layers]
    if light_json:
        cmd += ["--light-json", light_json]
    if light is not None:
        cmd += ["--light", ",".join(f"{v:.6f}" for v in light["direction_cam"]),
                "--strength", f"{light['strength']:.6f}", "--ambient", f"{light['ambient']:.6f}"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(r.stderr.strip()[-500:])


def gain_free_psnr(out, target, sel):
    """PSNR after the least-squares per-channel gain of out onto target inside sel."""
    o, t = out[sel], target[sel]
    g = (o * t).sum(0) / np.maximum((o * o).sum(0), 1e-9)
    return psnr(np.clip(out * g, 0, 1), target, sel)


def save(path, srgb):
    Image.fromarray((np.clip(srgb, 0, 1) * 255 + 0.5).astype(np.uint8)).save(path)


def mixed_lights(est_json, true_light):
    """The estimated light (its --light-json record) typed back in
    ("estset": what typing a light in changes by itself, the re-shader's
    `light_set`), and with one part from the true one: "truedir" the true
    direction at the estimated strength and ambient, "truelevel" the
    estimated direction at the true strength and ambient (the
    decomposition's units)."""
    est = json.load(open(est_json))
    d = np.asarray(est["direction"], float)
    d_est = d / max(np.linalg.norm(d), 1e-9)
    s_est = float(est.get("strength", np.linalg.norm(d)))
    return {"estset": {"direction_cam": d_est.tolist(), "strength": s_est, "ambient": est["ambient"]},
            "truedir": {"direction_cam": true_light["direction_cam"], "strength": s_est, "ambient": est["ambient"]},
            "truelevel": {"direction_cam": d_est.tolist(), "strength": true_light["strength"],
                          "ambient": true_light["ambient"]}}


def albedo_ratios(lay, z, mask):
    """(object, surroundings) of a `--layers` export `lay`: the albedo's mean
    luminance over the true albedo's (truth.npz `z`), in the export's crop at
    its working size; the object is mask > 0.99 where geometry is seen, the
    surroundings mask 0. NaN for an empty region."""
    info = json.load(open(os.path.join(lay, "layers.json")))
    crop, size = info["crop"], info["working_size"]
    albedo = read_exr(os.path.join(lay, "albedo.exr"))[..., :3]
    a_true = crop_resample(z["A_a"], crop, size)
    m_c = crop_resample(mask, crop, size)
    inside = (m_c > 0.99) & (crop_resample(z["cover"], crop, size) > 0.99)

    def ratio(sel):
        if not sel.any():
            return float("nan")
        return float((albedo[sel] @ LUM).mean() / max((a_true[sel] @ LUM).mean(), 1e-6))

    return ratio(inside), ratio(m_c <= 0.0)


def load_scene(d):
    """A held-out render's (meta, truth, mask path, background path, mask in
    [0,1], comp_a, comp_b, the paste in linear RGB: comp_b's object on comp_a)."""
    meta = json.load(open(os.path.join(d, "meta.json")))
    z = np.load(os.path.join(d, "truth.npz"))
    mask_path, bg = os.path.join(d, "mask.png"), os.path.join(d, "bg.png")
    mask = np.asarray(Image.open(mask_path).convert("L"), dtype=np.float64) / 255
    comp_a, comp_b = load_rgb(os.path.join(d, "comp_a.png")), load_rgb(os.path.join(d, "comp_b.png"))
    a_ = mask[..., None]
    lin = a_ * srgb_to_linear(comp_b) + (1 - a_) * srgb_to_linear(comp_a)
    return meta, z, mask_path, bg, mask, comp_a, comp_b, lin


def held_out_scenes(data, set_, split):
    """The held-out scene folders of `data` in id order, of one split ("all"
    for both): the render set's ids 9, 19, ... (the others were trained on);
    every rooms scene is held out. Unfinished scenes (no meta.json) are skipped."""
    ids = {int(f[1:]): os.path.join(data, f) for f in os.listdir(data)
           if f.startswith("s") and f[1:].isdigit() and os.path.exists(os.path.join(data, f, "meta.json"))}
    return [ids[i] for i in sorted(ids) if (set_ == "rooms" or i % 10 == 9)
            and (split == "all" or split_of(set_, i) == split)]


def eval_scene(bin_, d, variants, tmp, strips, light_parts=False):
    meta, z, mask_path, bg, mask, comp_a, comp_b, lin = load_scene(d)
    cam_lin, cam = camera_change(lin, mask, meta["id"])
    inputs = {"plain": linear_to_srgb(lin), "camera": linear_to_srgb(cam_lin)}
    paths = {}
    for k, img in inputs.items():
        paths[k] = os.path.join(tmp, f"x_{k}.png")
        save(paths[k], img)
    inside = mask > 0.99
    # The true light in the decomposition's units (layers_eval.py's k), from
    # the default run's layers on the plain composite.
    lay = os.path.join(tmp, "lay")
    run(bin_, bg, paths["plain"], mask_path, os.path.join(tmp, "k.png"), [], layers=lay)
    true_light = true_light_a(meta, z, mask, lay)
    # Level diagnostics: the object's albedo ratio relative to its surroundings'
    # (1 = the decomposition puts the object and the scene in the same units).
    obj_ratio, around_ratio = albedo_ratios(lay, z, mask)
    albedo_level = obj_ratio / max(around_ratio, 1e-6)
    row = {"id": meta["id"], "kind": meta["kind"], "camera": cam, "albedo_level": albedo_level}
    for kname, img in inputs.items():
        row[f"input_{kname}"] = psnr(img, comp_a, inside)
        row[f"input_{kname}_gainfree"] = gain_free_psnr(img, comp_a, inside)
    pics = []
    # The target's mean luminance inside the object, the denominator of every "/level".
    target_level = max(float((srgb_to_linear(comp_a)[inside] @ LUM).mean()), 1e-6)

    def score(k_, img):
        row[k_] = psnr(img, comp_a, inside)
        row[k_ + "/gainfree"] = gain_free_psnr(img, comp_a, inside)
        row[k_ + "/level"] = float((srgb_to_linear(img)[inside] @ LUM).mean() / target_level)

    for vname, flags in variants.items():
        for kname in inputs:
            for lname, light in (("est", None), ("true", true_light)):
                key = f"{vname}/{kname}/{lname}"
                if lname == "true" and light is None:
                    row[key] = row[key + "/gainfree"] = float("nan")
                    continue
                o = os.path.join(tmp, "o.png")
                parts = light_parts and lname == "est" and true_light is not None
                lj = os.path.join(tmp, "est_light.json") if parts else None
                run(bin_, bg, paths[kname], mask_path, o, flags, light, light_json=lj)
                img = load_rgb(o)
                score(key, img)
                if lname == "est":
                    pics.append(img)
                if parts:
                    for part, mixed in mixed_lights(lj, true_light).items():
                        po = os.path.join(tmp, f"o_{part}.png")
                        run(bin_, bg, paths[kname], mask_path, po, flags, mixed)
                        score(f"{vname}/{kname}/{part}", load_rgb(po))
    if strips:
        save(os.path.join(strips, f"c{meta['id']:05d}.png"),
             np.concatenate([comp_a, inputs["plain"], inputs["camera"]] + pics, 1))
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--split", default="select", choices=["select", "test", "all"])
    ap.add_argument("--set", default="render", choices=["render", "rooms"],
                    help="render: the re-shader's held-out renders (floor and walls only); rooms: "
                         "render/rooms.py's furnished rooms, half lit by a lamp")
    ap.add_argument("--render-data", default=None,
                    help="default training/data/render (set render), training/data/rooms_held (rooms)")
    ap.add_argument("--variant", action="append", default=[], metavar="NAME=FLAGS")
    ap.add_argument("--limit", type=int)
    ap.add_argument("--json")
    ap.add_argument("--strips", help="write comp_a | x | x camera | each variant's est output")
    ap.add_argument("--light-parts", action="store_true",
                    help="also the estimated light with the true direction (truedir) or the true "
                         "strength and ambient (truelevel): which part of the light costs what")
    a = ap.parse_args()
    variants = {"default": [], "no-albedo": ["--no-albedo"], "half": ["--albedo-strength", "0.25"]}
    if a.variant:
        variants = {}
        for v in a.variant:
            name, _, flags = v.partition("=")
            variants[name] = shlex.split(flags)
    if a.strips:
        os.makedirs(a.strips, exist_ok=True)
    bin_ = relight_bin()
    data = a.render_data or os.path.join(HERE, "data", "render" if a.set == "render" else "rooms_held")
    scenes = held_out_scenes(data, a.set, a.split)
    if a.limit:
        scenes = scenes[:a.limit]
    rows = []
    for d in scenes:
        with tempfile.TemporaryDirectory() as tmp:
            try:
                r = eval_scene(bin_, d, variants, tmp, a.strips, a.light_parts)
            except RuntimeError as e:
                print(f"{os.path.basename(d)}: relight failed: {e}", file=sys.stderr)
                continue
        rows.append(r)
        cells = "  ".join(f"{v} {r[f'{v}/plain/est']:5.2f}/{r[f'{v}/camera/est']:5.2f}" for v in variants)
        print(f"s{r['id']:05d} {r['kind']:8s} input {r['input_plain']:5.2f}/{r['input_camera']:5.2f}  {cells}"
              "  (plain/camera, est light)", flush=True)
    if not rows:
        sys.exit("no scenes evaluated")
    summary = summarize(rows, {"set": a.set, "split": a.split, "scenes": len(rows),
                               "variants": {k: " ".join(v) for k, v in variants.items()}})
    print(json.dumps(summary, indent=1))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump({"summary": summary, "scenes": rows}, fh, indent=1)


def summarize(rows, head):
    """Means of the PSNRs, and the level ratios (keys "albedo_level" and "*/level";
    not "*/truelevel", a PSNR) as medians."""
    keys = [k for k in rows[0] if k not in ("id", "kind", "camera")]
    levels = [k for k in keys if k == "albedo_level" or k.endswith("/level")]
    return {**head,
            "mean": {k: float(np.nanmean([r[k] for r in rows])) for k in keys if k not in levels},
            # Levels as ratios: the median, and the median factor off (exp median |log|).
            "level_median": {k: float(np.nanmedian([r[k] for r in rows])) for k in levels},
            "level_factor_off": {k: float(np.exp(np.nanmedian([abs(np.log(r[k])) for r in rows])))
                                 for k in levels}}


if __name__ == "__main__":
    main()
