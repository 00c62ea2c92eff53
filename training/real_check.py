#!/usr/bin/env python3
"""How far re-shading models move the object's shading level on real photos.

There is no ground truth for a photograph, but there is a sanity bound: a
model that makes an object five times darker than the Lambertian shading of
the fitted light, in a lit room, has learned something about renders that
does not hold for photos. This composes every foreground of
../shared/examples/foregrounds onto every background of
../shared/examples/backgrounds (plus the two shared composites) with
`relight compose --layers` (default placement, estimated light, no albedo
edit, --reshade none, 256 px working size: the re-shader's working size in
the app), then runs each model on the layers' channels and reports, per
composite, the ratio mean(S_net) / mean(S~) inside the mask, for an
estimated light (light_set 0) and, for ten-input models, for the same light
set by the user (light_set 1). `--level-band 0.15` applies the app's level
guard to the network's shading first (what the app shows); without it the
raw network is measured.

Layers are cached in training/data/real_grid/ (git-ignored; the photos are not
the project's). Usage:

    real_check.py MODEL.onnx [MODEL2.onnx ...] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import prepare as P  # noqa: E402
from eval import decode, level_guard, run  # noqa: E402

EXAMPLES = P.EXAMPLES


def composites(out):
    """(name, layers folder) for every background x foreground pair and the shared composites."""
    binary = P.relight_bin()
    done = []
    for name, args in P.example_jobs():
        layers = os.path.join(out, name)
        if not os.path.exists(os.path.join(layers, "reshade_input.npy")):
            r = subprocess.run([binary] + args + ["--out", layers + ".png", "--layers", layers, "--no-albedo",
                                                  "--reshade", "none", "--max-size", "256"],
                               capture_output=True, text=True)
            if r.returncode:
                print(f"{name}: failed: {r.stderr.strip()}", flush=True)
                continue
        done.append((name, layers))
    return done


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("models", nargs="+")
    ap.add_argument("--out", default=os.path.join(HERE, "data", "real_grid"))
    ap.add_argument("--json", default=None)
    ap.add_argument("--level-band", type=float, default=0.0,
                    help="apply the app's level guard (src/reshade.rs LEVEL_BAND, 0.15) as the app does; "
                    "0 = the raw network")
    a = ap.parse_args()
    import onnxruntime as ort

    if not os.path.isdir(EXAMPLES):
        sys.exit(f"no examples at {EXAMPLES}")
    os.makedirs(a.out, exist_ok=True)
    items = composites(a.out)
    result = {}
    for model in a.models:
        sess = ort.InferenceSession(model, providers=["CPUExecutionProvider"])
        ten = sess.get_inputs()[0].shape[1] == 10
        rows = {}
        for name, layers in items:
            x, _ = P.reshade_input(layers)
            inside = x[0] > 0.5
            if inside.sum() < 20:
                continue
            sl = decode(x[4])
            row = {}
            for flag in ((0.0, 1.0) if ten else (None,)):
                xx = x if flag is None else np.concatenate([x, np.full_like(x[:1], flag)])
                sn = level_guard(decode(run(sess, xx)[0]), sl, inside, a.level_band)
                row["estimated" if not flag else "set"] = float(sn[inside].mean() / max(sl[inside].mean(), 1e-6))
            rows[name] = row
        logs = np.log([r["estimated"] for r in rows.values()])
        summary = {"composites": len(rows), "median_ratio": float(np.exp(np.median(logs))),
                   "min_ratio": float(np.exp(logs.min())), "max_ratio": float(np.exp(logs.max())),
                   "mean_abs_log2_ratio": float(np.abs(logs).mean() / np.log(2))}
        if ten:
            sl_ = np.log([r["set"] for r in rows.values()])
            summary.update({"set_median_ratio": float(np.exp(np.median(sl_))), "set_min_ratio": float(np.exp(sl_.min())),
                            "set_max_ratio": float(np.exp(sl_.max()))})
        print(model)
        for name, r in rows.items():
            print(f"  {name:28s} " + "  ".join(f"{k} {v:.2f}" for k, v in r.items()))
        print("  " + json.dumps(summary), flush=True)
        result[os.path.relpath(model, os.path.dirname(HERE))] = {"summary": summary, "composites": rows}
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(result, fh, indent=1)


if __name__ == "__main__":
    main()
