#!/usr/bin/env python3
"""Trains the intrinsic network (layers_model.IntrinsicNet) on training/data/layers.

Same data, crops and camera pipeline as the normals net (layers_train.py):
batches alternate whole scenes and object crops (loss weighted 4:1 inside
the object), every image passes a random camera pipeline (exposure, white
balance, vignetting, tone curve, sRGB or gamma, contrast, blur, noise,
JPEG), half are mirrored.

Target. The app decodes the camera's output with the exact sRGB curve and
needs `albedo * shading == image`, so the target RGB shading is the
*decoded clean* image (after the tone curve, before blur, noise and JPEG)
divided by the true albedo. White balance and the light's colour thus both
land in the shading, as DESIGN section 1 asks: the albedo keeps only the
object's own colour. Pixels that clip, or whose albedo is near black, are
left out of the loss.

Loss (scale-invariant where the scale is unknowable, LEARNED-LAYERS.md):
  - log shading luminance, scale-invariant MSE with lambda 0.85 (a little
    absolute scale is learned, so albedo stays in range);
  - the gradient of the log-luminance error, L1, at full and half size
    (sharp cast-shadow edges, no texture in the shading);
  - log chromaticity of the shading, L1 (the light's colour);
  - with `--level-weight W` (default 0, the shipped recipe), W x the
    squared gap between the mean log error inside the object and around it
    in object crops (`level_term`): the object's albedo level relative to
    its surroundings, which the si-MSE only weighs by area. Tried at 2
    (then 4) from the shipped net, 2026-12-24: not shipped, the held-out
    test composites did not follow select (INTRINSIC_MODEL_CARD.md).

The body starts from the normals net's checkpoint
(training/checkpoints_layers/last.pt) minus its mask input: its encoder
already reads photo-like images; the head's last layer starts at zero
(untrained output: grey shading 0.5 everywhere).

Fine-tuning: `--init-onnx FILE` starts from an exported intrinsic net
instead (every weight whose name and shape match; the second run starts
from the shipped assets/models/intrinsic.onnx, see run.sh
train-intrinsic-more).

Optimiser, schedule and checkpoints as layers_train.py, in
training/checkpoints_intrinsic/. No held-out scene is read here.

Usage: intrinsic_train.py [--minutes 60] [--data training/data/layers [DIR ...]] [--init-onnx F]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from clock import Clock  # noqa: E402
from layers_model import IntrinsicNet  # noqa: E402
from layers_train import camera, crop_box, load_scenes, resize  # noqa: E402
from model import init_from_onnx  # noqa: E402

LUM_T = torch.tensor([0.2126, 0.7152, 0.0722]).view(3, 1, 1)


def srgb_decode(x):
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.04045, x / 12.92, np.power((x + 0.055) / 1.055, 2.4)).astype(np.float32)


def sample(rng, sc, obj, size):
    """One sample: (input [3,h,w], target RGB shading [3,h,w], weight [1,h,w])."""
    lin = sc["img"][int(rng.integers(2))].astype(np.float32)
    mask = sc["mask"].astype(np.float32) / 255
    sl = crop_box(rng, mask, obj)
    if sl is None:
        return None
    img, tone = camera(rng, lin[sl], clean=True)
    A = sc["A"][sl].astype(np.float32)
    ok = sc["valid"][sl] & (tone.max(-1) < 0.985) & (A.min(-1) > 0.03)
    w, h = size
    x = resize(img, w, h)
    a = resize(A, w, h).clamp(min=1e-3)
    s = resize(srgb_decode(tone), w, h) / a
    wt = (resize(ok[..., None].astype(np.float32), w, h) > 0.999).float()
    if obj:
        wt = wt * (1 + 3 * resize(sc["mask"][sl][..., None].astype(np.float32) / 255, w, h))
    if rng.random() < 0.5:
        x, s, wt = x.flip(-1), s.flip(-1), wt.flip(-1)
    return x, s, wt


def batch(rng, scenes, obj, n, size):
    out = []
    while len(out) < n:
        s = sample(rng, scenes[int(rng.integers(len(scenes)))], obj, size)
        if s is not None:
            out.append(s)
    return [torch.stack(c) for c in zip(*out)]


def wmean(v, w):
    return (v * w).sum(dim=(1, 2, 3)) / w.sum(dim=(1, 2, 3)).clamp(min=1.0)


def grad_l1(d, w):
    gx = (d[..., 1:] - d[..., :-1]).abs() * (w[..., 1:] * w[..., :-1])
    gy = (d[..., 1:, :] - d[..., :-1, :]).abs() * (w[..., 1:, :] * w[..., :-1, :])
    return (gx.sum() + gy.sum()) / (w.sum() * 2).clamp(min=1.0)


def level_term(d, wt):
    """Mean over object crops of (mean d inside the object - mean d around it)^2.

    `d` is the log shading-luminance error, so this is the object's albedo
    level relative to its surroundings, in log units (composite_eval's
    "albedo_level", off ~1.4x on held-out renders: level_check.py). Object
    pixels are those weighted over 2.5 (mask > 0.5, `sample`), surroundings
    those weighted 1 exactly (mask 0); a whole-scene batch has no object and
    gives 0."""
    inside = (wt > 2.5).float()
    around = ((wt > 0.5) & (wt < 1.0 + 1e-6)).float()
    has = ((inside.sum(dim=(1, 2, 3)) > 16) & (around.sum(dim=(1, 2, 3)) > 16)).float()
    gap = wmean(d, inside) - wmean(d, around)
    return (has * gap * gap).sum() / has.sum().clamp(min=1.0)


def loss_fn(pred, target, wt, level_weight=0.0):
    """Returns (total, si-log luminance, gradient, chroma, level) for [N,4,h,w] predictions."""
    inv = pred[:, :1].clamp(1e-4, 1 - 1e-4)
    log_l = torch.log(1 / inv - 1)
    lum_t = (target * LUM_T).sum(1, keepdim=True).clamp(min=1e-4)
    d = log_l - torch.log(lum_t)
    m = wmean(d, wt)
    si = (wmean(d * d, wt) - 0.85 * m * m).mean()
    wp = F.avg_pool2d(wt, 2)
    dp = F.avg_pool2d(d * wt, 2) / wp.clamp(min=1e-3)
    g = grad_l1(d, wt) + grad_l1(dp, (wp > 0.999).float())
    chroma_t = (target / lum_t).clamp(min=1e-3)
    c = wmean((torch.log(pred[:, 1:4].clamp(min=1e-3)) - torch.log(chroma_t)).abs().mean(1, keepdim=True), wt).mean()
    lv = level_term(d, wt)
    return si + 0.5 * g + c + level_weight * lv, si, g, c, lv


def init_from_normals(net, path):
    """Copies the normals net's weights, dropping its mask input channel."""
    st = torch.load(path, map_location="cpu", weights_only=False)["model"]
    own = net.state_dict()
    for k, v in st.items():
        if k == "enc.0.0.conv.weight":
            v = v[:, :3]
        elif k == "head.0.0.weight":
            v = v[:, :-1]
        elif k.startswith("head.1."):
            continue  # the output layer stays at zero (4 outputs, not 3)
        own[k] = v
    net.load_state_dict(own)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", nargs="+", default=[os.path.join(HERE, "data", "layers")],
                    help="one or more scene folders, read together")
    ap.add_argument("--ckpt", default=os.path.join(HERE, "checkpoints_intrinsic"))
    ap.add_argument("--init", default=os.path.join(HERE, "checkpoints_layers", "last.pt"))
    ap.add_argument("--init-onnx", default=None,
                    help="start from this exported intrinsic net instead of --init (fine-tuning)")
    ap.add_argument("--minutes", type=float, default=60)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--level-weight", type=float, default=0.0,
                    help="weight of the object-vs-surroundings level term (level_term; 0: the shipped recipe)")
    ap.add_argument("--limit", type=int, default=None, help="at most this many scenes per --data folder")
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    os.makedirs(a.ckpt, exist_ok=True)
    t_load = time.time()
    scenes = load_scenes(a.data, a.limit)
    print(f"{len(scenes)} scenes loaded in {time.time() - t_load:.0f}s", flush=True)
    net = IntrinsicNet()
    opt = torch.optim.AdamW(net.parameters(), lr=a.lr, weight_decay=1e-4)
    step, log, st = 0, [], None
    last = os.path.join(a.ckpt, "last.pt")
    if os.path.exists(last):
        st = torch.load(last, map_location="cpu", weights_only=False)
        net.load_state_dict(st["model"])
        opt.load_state_dict(st["opt"])
        step, log = st["step"], st.get("log", [])
        print(f"resumed at step {step}", flush=True)
    elif a.init_onnx:
        got = init_from_onnx(net, a.init_onnx)
        if got != len(net.state_dict()):
            sys.exit(f"{a.init_onnx}: only {got} of {len(net.state_dict())} tensors match IntrinsicNet")
        print(f"all {got} tensors from {a.init_onnx}", flush=True)
    elif a.init and os.path.exists(a.init):
        init_from_normals(net, a.init)
        print(f"body initialised from {a.init}", flush=True)
    clock = Clock(a.ckpt, a.minutes, st and st.get("clock"))
    print(f"this run: {clock.report()}", flush=True)
    rng = np.random.default_rng([11, step])
    saved, first = time.time(), step
    run = []

    def save():
        torch.save({"model": net.state_dict(), "opt": opt.state_dict(), "step": step, "log": log,
                    "scenes": len(scenes), "clock": clock.state()}, last + ".tmp")
        os.replace(last + ".tmp", last)

    while clock.running():
        frac = clock.frac()
        lr = a.lr * (0.05 + 0.95 * 0.5 * (1 + np.cos(np.pi * min(frac, 1.0))))
        lr *= min(1.0, (step - first + 1) / 100)
        for g in opt.param_groups:
            g["lr"] = lr
        obj = step % 2 == 1
        if obj:
            side = int(rng.choice([128, 160, 192, 224]))
            x, t, wt = batch(rng, scenes, obj, max(6, int(12 * (160 / side) ** 2)), (side, side))
        else:
            size = [(256, 192), (320, 224), (224, 160)][int(rng.integers(3))]
            x, t, wt = batch(rng, scenes, obj, max(4, int(8 * 256 * 192 / (size[0] * size[1]))), size)
        total, si, g, c, lv = loss_fn(net(x), t, wt, a.level_weight)
        opt.zero_grad()
        total.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        opt.step()
        run.append([total.item(), si.item(), g.item(), c.item(), lv.item()])
        step += 1
        clock.tick()
        if step % 50 == 0:
            r = np.mean(run, 0)
            log.append({"step": step, "loss": float(r[0]), "si": float(r[1]), "grad": float(r[2]),
                        "chroma": float(r[3]), "level": float(r[4]), "t": clock.active})
            print(f"step {step} loss {r[0]:.4f} (si {r[1]:.4f} grad {r[2]:.4f} chroma {r[3]:.4f} "
                  f"level {r[4]:.4f}) "
                  f"lr {lr:.2e} {clock.active:.0f}s active", flush=True)
            run = []
        if time.time() - saved > 180:
            save()
            saved = time.time()
    save()
    print(f"stopped at step {step}", flush=True)


if __name__ == "__main__":
    main()
