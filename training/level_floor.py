#!/usr/bin/env python3
"""How much of the end-to-end composite's PSNR an object's brightness level can
win back at all, on the held-out composites (composite_eval.py's "plain"
paste, estimated light).

In these composites the object's pixels come from comp_b, lit by light B,
whose strength is drawn independently of light A's (render.py: irradiance
U(1, 4) each, ambient a random share of it). From the paste alone, the
object's albedo level is therefore ambiguous: brighter albedo under dimmer
light reads the same. What can be known is

  y = log A + r     the albedo the object would have if its pixels were lit
                    by light A (r = log of the object's true shading under B
                    over under A, mean over the object), and
  log A             drawn from the generator's albedo prior.

The best any estimator can do with that (Gaussian prior and noise, both
fitted on these very held-out scenes: an oracle that flatters it) is the
posterior mean; its error is the "bayes" level below. Per scene this runs
`relight harmonize` (default models, estimated light), then scores

  ours     the output as it is;
  bayes    the output rescaled (one gain on its luminance, inside the mask)
           to the target's level times exp(bayes error): our shading's
           shape with the best level the paste allows;
  perfect  the output rescaled to the target's level exactly: what is left
           is the shape (shading and albedo texture).

Mean PSNR inside the object (mask > 0.99) against comp_a, and the standard
deviation of the log level error (ours, bayes), per set and split.
Measured 2026-12-24 (stop 35), shipped models of cbe7eb4 with fine shading
(0.5; without it: ours 15.50 / 13.99 / 15.82 / 14.48, perfect 18.77 /
17.28 / 19.66 / 17.96):
  render select  ours 15.68  bayes 17.17  perfect 19.24   sd ours 0.46 bayes 0.38
  render test    ours 13.97  bayes 14.63  perfect 17.42   sd ours 0.58 bayes 0.61
  rooms  select  ours 16.00  bayes 17.42  perfect 20.09   sd ours 0.61 bayes 0.50
  rooms  test    ours 14.50  bayes 16.12  perfect 18.08   sd ours 0.65 bayes 0.44
Issue 11 asks classical + 5 dB: 18.66 (render test), 17.25 (rooms test).
Not even a perfect level reaches the render figure with today's shape, and
the level the paste allows leaves both short (4.0 and 1.1 dB).

Usage: level_floor.py [--json F] [--limit N]   (needs render-held-out, render-rooms-held-out, a release build)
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
from composite_eval import held_out_scenes, load_scene, run, save  # noqa: E402
from layers_eval import load_rgb, psnr, split_of  # noqa: E402
from prepare import linear_to_srgb, relight_bin, srgb_to_linear  # noqa: E402

LUM = np.array([0.2126, 0.7152, 0.0722])
SETS = (("render", "render"), ("rooms", "rooms_held"))


def scene_row(bin_, set_, d):
    """One scene's output and the truth the level analysis needs."""
    meta, z, mask_path, bg, mask, comp_a, _, lin = load_scene(d)
    inside = mask > 0.99
    seen = inside & (z["cover"] > 0.99) & z["valid_a"] & z["valid_b"]
    if seen.sum() < 20:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        x, o = os.path.join(tmp, "x.png"), os.path.join(tmp, "o.png")
        save(x, linear_to_srgb(lin))
        run(bin_, bg, x, mask_path, o, [])
        out = srgb_to_linear(load_rgb(o))
    target = srgb_to_linear(comp_a)
    return {"id": meta["id"], "split": split_of(set_, meta["id"]), "out": out, "comp_a": comp_a,
            "mask": mask, "inside": inside,
            "log_albedo": float(np.log((z["A_a"][seen] @ LUM).mean())),
            "log_light_ratio": float(np.log(z["S_b"][seen].mean() / z["S_a"][seen].mean())),
            "level_target": float((target[inside] @ LUM).mean()),
            "level_out": float((out[inside] @ LUM).mean())}


def rescaled_psnr(row, level):
    """PSNR of the output with its luminance inside the mask moved to `level`."""
    f = level / max(row["level_out"], 1e-9)
    o = row["out"] * (1 + row["mask"][..., None] * (f - 1))
    return psnr(linear_to_srgb(np.clip(o, 0, 1)), row["comp_a"], row["inside"])


def analyse(rows):
    """Per split: mean PSNRs (ours, bayes, perfect) and level-error spreads."""
    la = np.array([r["log_albedo"] for r in rows])
    lr = np.array([r["log_light_ratio"] for r in rows])
    mu, sa, mr, sr = la.mean(), la.std(), lr.mean(), lr.std()
    per = {}
    for r in rows:
        y = r["log_albedo"] + r["log_light_ratio"]
        post = (mu / sa**2 + (y - mr) / sr**2) / (1 / sa**2 + 1 / sr**2)
        e = post - r["log_albedo"]
        ours = psnr(linear_to_srgb(np.clip(r["out"], 0, 1)), r["comp_a"], r["inside"])
        per.setdefault(r["split"], []).append({
            "id": r["id"], "ours": ours, "bayes": rescaled_psnr(r, r["level_target"] * np.exp(e)),
            "perfect": rescaled_psnr(r, r["level_target"]), "bayes_level_error": float(e),
            "our_level_error": float(np.log(r["level_out"] / r["level_target"]))})
    summary = {"prior": {"log_albedo_mean": mu, "log_albedo_sd": sa, "log_light_ratio_mean": mr,
                         "log_light_ratio_sd": sr}}
    for split, v in sorted(per.items()):
        summary[split] = {"scenes": len(v), **{k: float(np.mean([s[k] for s in v]))
                                               for k in ("ours", "bayes", "perfect")},
                          "level_error_sd": {"ours": float(np.std([s["our_level_error"] for s in v])),
                                             "bayes": float(np.std([s["bayes_level_error"] for s in v]))}}
    return summary, per


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json")
    ap.add_argument("--limit", type=int, help="only the first N scenes of each set (a quick check)")
    a = ap.parse_args()
    bin_ = relight_bin()
    result = {}
    for set_, folder in SETS:
        scenes = held_out_scenes(os.path.join(HERE, "data", folder), set_, "all")[:a.limit]
        rows = [r for r in (scene_row(bin_, set_, d) for d in scenes) if r is not None]
        if len(rows) < 3:
            sys.exit(f"{set_}: too few held-out scenes ({len(rows)}); render them first (training/run.sh)")
        summary, per = analyse(rows)
        for split in ("select", "test"):
            if split in summary:
                s = summary[split]
                print(f"{set_:6s} {split:6s} ours {s['ours']:.2f}  bayes {s['bayes']:.2f}  perfect {s['perfect']:.2f}"
                      f"   sd ours {s['level_error_sd']['ours']:.2f} bayes {s['level_error_sd']['bayes']:.2f}",
                      flush=True)
        result[set_] = {"summary": summary, "scenes": per}
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(result, fh, indent=1)


if __name__ == "__main__":
    main()
