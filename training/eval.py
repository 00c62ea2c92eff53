#!/usr/bin/env python3
"""Validation on the held-out scenes (training/data/samples/val, scene id % 10 == 9).

The held-out scenes are split in two (`split_of`): "select" (id % 20 == 9),
which train.py uses to pick its checkpoint, and "test" (id % 20 == 19), which
nothing in training ever reads: the test figures carry no selection bias.

Runs the exported ONNX model through ONNX Runtime exactly as shipped (inputs
edge-padded to multiples of 32, output cropped back) and compares, inside the
object mask (mask > 0.5 and target valid), against the true rendered shading
in the decomposition's units:

  shading MSE   mean (S - S_true)^2, pooled over all masked pixels of all samples
  image PSNR    I = A * S with the app's albedo A, linear RGB, peak 1:
                10 log10(1 / MSE); "pooled" uses the pooled MSE, "mean" averages
                per-sample PSNRs
  image SSIM    of the same I against A * S_true (Gaussian window, sigma 1.5,
                channels averaged), averaged over the mask, then over samples

for (a) the Lambertian input S~ (channel 4 of the input) and (b) the network;
per sample variant too (a: estimated light, b: edited light, x: object from
another light), per object kind within each split, over all held-out samples and over each split, and the mean
shading inside the mask (Lambertian, network, truth: does the net move the
level, and toward the truth?). A ten-input model gets light_set = 1 on b
samples (the light was set), 0 otherwise, as the app gives it. Writes a JSON
summary.

Usage: eval.py [--model assets/models/reshade.onnx] [--json training/eval_results.json]
"""

from __future__ import annotations

import argparse
import glob
import json
import os

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def decode(inv):
    return 1.0 / np.clip(inv, 1e-3, 1.0) - 1.0


def run(sess, x):
    _, h, w = x.shape
    H, W = -(-h // 32) * 32, -(-w // 32) * 32
    xp = np.pad(x, ((0, 0), (0, H - h), (0, W - w)), mode="edge")[None]
    return sess.run(None, {sess.get_inputs()[0].name: xp.astype(np.float32)})[0][0, :, :h, :w]


def split_of(scene_id: int) -> str:
    """Which half of the held-out scenes: "select" (checkpoint choice) or "test"."""
    return "select" if scene_id % 20 == 9 else "test"


def _blur(img, sigma=1.5, radius=3):
    """Gaussian blur of a 2-D array (edge-replicated), for SSIM's local statistics."""
    k = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    k /= k.sum()
    p = np.pad(img, radius, mode="edge")
    p = sum(k[i] * p[:, i:i + img.shape[1]] for i in range(len(k)))
    return sum(k[i] * p[i:i + img.shape[0]] for i in range(len(k)))


def ssim(img, ref, m):
    """Mean SSIM (Gaussian window, sigma 1.5, constants for peak 1) of two
    [3,H,W] linear images, channels averaged, over the pixels of mask m."""
    c1, c2 = 0.01 ** 2, 0.03 ** 2
    out = []
    for x, y in zip(np.clip(img, 0, 1), np.clip(ref, 0, 1)):
        mx, my = _blur(x), _blur(y)
        vx, vy, cxy = _blur(x * x) - mx * mx, _blur(y * y) - my * my, _blur(x * y) - mx * my
        s = ((2 * mx * my + c1) * (2 * cxy + c2)) / ((mx * mx + my * my + c1) * (vx + vy + c2))
        out.append(s[m].mean())
    return float(np.mean(out))


def level_guard(sn, sl, m, band):
    """The app's level guard (src/reshade.rs): the network's shading scaled so
    that its mean inside the mask is within `band` (e.g. 0.15 = +-15%) of the
    Lambertian input's; 0 or None leaves it as it is."""
    if not band:
        return sn
    r = sn[m].mean() / max(sl[m].mean(), 1e-6)
    return sn * (np.clip(r, 1 - band, 1 + band) / max(r, 1e-6))


def psnr(mse):
    return float(10 * np.log10(1.0 / max(mse, 1e-12)))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default=os.path.join(os.path.dirname(HERE), "assets", "models", "reshade.onnx"))
    ap.add_argument("--data", default=os.path.join(HERE, "data", "samples", "val"))
    ap.add_argument("--json", default=os.path.join(HERE, "eval_results.json"))
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--level-band", type=float, default=0.0,
                    help="apply the app's level guard with this band (0.15 = +-15%%); 0 = the raw network")
    a = ap.parse_args()
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = a.threads
    sess = ort.InferenceSession(a.model, so, providers=["CPUExecutionProvider"])
    n_in = sess.get_inputs()[0].shape[1]  # 9 (paper) or 10 (+ light_set)
    files = sorted(glob.glob(os.path.join(a.data, "*.npz")))
    groups = {}
    for f in files:
        z = np.load(f)
        x, t, alb, v = z["input"], z["target"], z["albedo"], z["valid"]
        m = (x[0] > 0.5) & v[0]
        if m.sum() < 20:
            continue
        st = decode(t[0])
        sl = decode(x[4])
        if n_in == 10:  # the app's nine + light_set (model.py): set for b, the edited light
            x = np.concatenate([x, np.full_like(x[:1], 1.0 if str(z["variant"]) == "b" else 0.0)])
        sn = level_guard(decode(run(sess, x)[0]), sl, (x[0] > 0.5) & np.isfinite(sl), a.level_band)
        sp = split_of(int(z["scene"]))
        var = "variant_" + str(z["variant"])
        kind = "kind_" + json.loads(str(z["meta"])).get("kind", "unknown")
        ref = alb * st[None]
        ss_l, ss_n = ssim(alb * sl[None], ref, m), ssim(alb * sn[None], ref, m)
        for name in ("all", var, sp, f"{sp}_{var}", f"{sp}_{kind}"):
            g = groups.setdefault(name, {"n": 0, "px": 0, "se_l": 0.0, "se_n": 0.0, "ie_l": 0.0, "ie_n": 0.0,
                                         "psnr_l": [], "psnr_n": [], "ssim_l": [], "ssim_n": [], "scenes": set(),
                                         "sum_l": 0.0, "sum_n": 0.0, "sum_t": 0.0})
            g["n"] += 1
            g["scenes"].add(int(z["scene"]))
            g["px"] += int(m.sum())
            g["sum_l"] += float(sl[m].sum())
            g["sum_n"] += float(sn[m].sum())
            g["sum_t"] += float(st[m].sum())
            g["se_l"] += float(((sl - st)[m] ** 2).sum())
            g["se_n"] += float(((sn - st)[m] ** 2).sum())
            il = ((alb * (sl - st)[None])[:, m] ** 2)
            inn = ((alb * (sn - st)[None])[:, m] ** 2)
            g["ie_l"] += float(il.sum())
            g["ie_n"] += float(inn.sum())
            g["psnr_l"].append(psnr(il.mean()))
            g["psnr_n"].append(psnr(inn.mean()))
            g["ssim_l"].append(ss_l)
            g["ssim_n"].append(ss_n)
    out = {"model": os.path.relpath(a.model, os.path.dirname(HERE)), "data": os.path.relpath(a.data, HERE)}
    for name, g in sorted(groups.items()):
        mse_l, mse_n = g["se_l"] / g["px"], g["se_n"] / g["px"]
        out[name] = {
            "samples": g["n"], "scenes": len(g["scenes"]), "masked_pixels": g["px"],
            "shading_mse_lambertian": mse_l, "shading_mse_network": mse_n, "ratio_network_over_lambertian": mse_n / mse_l,
            "image_psnr_pooled_lambertian": psnr(g["ie_l"] / (3 * g["px"])),
            "image_psnr_pooled_network": psnr(g["ie_n"] / (3 * g["px"])),
            "image_psnr_mean_lambertian": float(np.mean(g["psnr_l"])),
            "image_psnr_mean_network": float(np.mean(g["psnr_n"])),
            "image_ssim_mean_lambertian": float(np.mean(g["ssim_l"])),
            "image_ssim_mean_network": float(np.mean(g["ssim_n"])),
            # Mean shading inside the mask: does the net move the level, and toward the truth?
            "mean_shading_lambertian": g["sum_l"] / g["px"], "mean_shading_network": g["sum_n"] / g["px"],
            "mean_shading_truth": g["sum_t"] / g["px"],
        }
    print(json.dumps(out, indent=1))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
