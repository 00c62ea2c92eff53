#!/usr/bin/env python3
"""Trains the normals network or the depth network (layers_model.py) on training/data/layers.

Each step is one batch of whole scenes (mask plane 0, loss on every pixel
that sees geometry) or one batch of object crops (the mask's bounding box
plus a random 30-70% margin, as `pipeline::object_rect` crops with 50%; mask
plane = the object's coverage; loss weighted 4:1 inside the object). Every
image goes through a random camera pipeline first, so photographs are in
distribution (../shared/LEARNED-LAYERS.md): exposure, white balance, tone
curve, sRGB, sensor noise, blur, vignetting, JPEG at q 60-95. Half the
samples are mirrored left-right (normal x negated), so left and right
lights and surfaces are equally common.

Loss (normals): 1 - cos(angle) plus 0.25 * |1 - |n|| (keeps the raw output
near unit length, so the ONNX model is usable before normalisation too),
plus `--grad-weight` x the L1 of the normals' x/y differences against the
truth's (flat faces must stay flat: a domed face has a gradient where the
truth has none).

Fine-tuning (`--init-onnx FILE` for normals too, `--obj-every`,
`--boxy-weight`): starts from an exported model, draws more object steps
and more boxy scenes (boxes, box stacks, shelves, tables, chairs) for them.

Loss (`--net depth`): scale- and shift-invariant, on the disparity 1 / ray
distance (larger = closer, DESIGN §1): prediction and truth are each
normalised by their weighted mean and mean absolute deviation, then the L1
of the difference plus 0.5 x the L1 of its x/y gradients at four scales
(MiDaS's trimmed-free variant; ../shared/LEARNED-LAYERS.md). The sign is
kept (the normalisation's scale is positive), so nearer stays larger. With
`--init-onnx` (default: the shipped assets/models/normals.onnx) the body
starts from the normals network's weights: the geometry it already knows.

Optimiser: AdamW (weight decay 1e-4), gradient-norm clip 1, learning rate
cosine from --lr to 5% of it over the run's --minutes of *active* time
(a step that took over 30 s counts as 30 s, so `kill -STOP` to make room for
a build does not eat the schedule). Checkpoints to
training/checkpoints_layers/ (last.pt every 3 minutes and at the end); a
rerun resumes an interrupted run to its --minutes in all, and a finished
one trains nothing (clock.py). No held-out scene is read here: the final
checkpoint is the model (layers_eval.py measures it afterwards).

Usage: layers_train.py [--net normals|depth] [--minutes 50] [--data training/data/layers [DIR ...]]
"""

from __future__ import annotations

import argparse
import glob
import io
import json
import os
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F
from PIL import Image

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from clock import Clock  # noqa: E402
from layers_model import DepthNet, NormalsNet  # noqa: E402
from model import init_from_onnx  # noqa: E402

LUM = np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)


def load_scenes(roots, limit=None):
    """Every finished scene of the folders `roots`, in order; `limit`: at most this many per folder."""
    dirs = [d for root in roots for d in sorted(glob.glob(os.path.join(root, "l*")))[:limit]]
    scenes = []
    for d in dirs:
        if not os.path.exists(os.path.join(d, "meta.json")) or ".tmp" in d:
            continue
        z = np.load(os.path.join(d, "truth.npz"))
        kind = json.load(open(os.path.join(d, "meta.json")))["kind"]
        scenes.append({
            "img": [z["img_a"], z["img_b"]], "N": z["N"], "A": z["A"], "valid": z["valid"], "mask": z["mask"],
            "D": z["D"], "kind": kind,
        })
    return scenes


def srgb(x):
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def camera(rng, lin, clean=False):
    """A random camera pipeline: linear HDR [H,W,3] -> sRGB-like [H,W,3] in [0,1].

    With `clean`, also returns the image after the tone curve but before
    blur, noise and JPEG (the same random draws either way)."""
    lum = lin @ LUM
    e = rng.uniform(0.5, 1.0) / max(np.percentile(lum, rng.uniform(90, 99.5)), 1e-4)
    wb = np.exp(rng.normal(0, 0.12, 3)).astype(np.float32)
    wb /= wb @ LUM
    x = lin * e * wb
    h, w = x.shape[:2]
    if rng.random() < 0.4:  # vignetting
        yy, xx = np.mgrid[0:h, 0:w]
        r2 = ((xx - w / 2) ** 2 + (yy - h / 2) ** 2) / ((w / 2) ** 2 + (h / 2) ** 2)
        x = x * (1 - rng.uniform(0.1, 0.4) * r2)[..., None]
    # Tone: a filmic shoulder or a plain clip, then sRGB or a gamma curve.
    if rng.random() < 0.5:
        k = rng.uniform(0.5, 2.0)
        x = x * (1 + x / (k * k)) / (1 + x)  # Reinhard with white point k (maps k to 1)
    x = srgb(x) if rng.random() < 0.7 else np.power(np.clip(x, 0, 1), 1 / rng.uniform(1.8, 2.6))
    if rng.random() < 0.3:  # contrast S-curve
        a = rng.uniform(-0.5, 0.5)
        x = x + a * x * (1 - x) * (2 * x - 1)
    tone = np.clip(x, 0, 1).astype(np.float32)
    if rng.random() < 0.3:  # slight blur
        t = torch.from_numpy(np.ascontiguousarray(x.transpose(2, 0, 1)))[None].float()
        s = rng.uniform(0.4, 1.0)
        k = torch.exp(-(torch.arange(-2, 3).float() ** 2) / (2 * s * s))
        k = (k / k.sum()).view(1, 1, 1, 5).repeat(3, 1, 1, 1)
        t = F.conv2d(F.pad(t, (2, 2, 0, 0), mode="replicate"), k, groups=3)
        t = F.conv2d(F.pad(t, (0, 0, 2, 2), mode="replicate"), k.transpose(2, 3), groups=3)
        x = t[0].numpy().transpose(1, 2, 0)
    x = x + rng.normal(0, rng.uniform(0.0, 0.03), x.shape) * (0.3 + np.sqrt(np.clip(x, 0, 1)))
    x = np.clip(x, 0, 1)
    if rng.random() < 0.6:
        buf = io.BytesIO()
        Image.fromarray((x * 255 + 0.5).astype(np.uint8)).save(buf, "JPEG", quality=int(rng.integers(60, 96)))
        x = np.asarray(Image.open(buf), dtype=np.float32) / 255
    return (x.astype(np.float32), tone) if clean else x.astype(np.float32)


def resize(a, w, h, mode="bilinear"):
    t = torch.from_numpy(np.ascontiguousarray(a.transpose(2, 0, 1)))[None].float()
    t = F.interpolate(t, size=(h, w), mode=mode, **({"align_corners": False} if mode == "bilinear" else {}))
    return t[0]


def crop_box(rng, mask, obj):
    """The crop: an object's box plus a 30-70% margin, or 60-100% of the scene."""
    H, W = mask.shape
    if obj:
        ys, xs = np.nonzero(mask > 0.5)
        if len(xs) < 16:
            return None
        x0, x1, y0, y1 = xs.min(), xs.max() + 1, ys.min(), ys.max() + 1
        side = max(x1 - x0, y1 - y0)
        m = side * rng.uniform(0.3, 0.7)
        cx = (x0 + x1) / 2 + rng.uniform(-0.1, 0.1) * side
        cy = (y0 + y1) / 2 + rng.uniform(-0.1, 0.1) * side
        half = side / 2 + m
        return slice(int(max(0, cy - half)), int(min(H, cy + half))), slice(int(max(0, cx - half)), int(min(W, cx + half)))
    f = rng.uniform(0.6, 1.0)
    cw, ch = int(W * f), int(H * f)
    a0, b0 = int(rng.integers(0, W - cw + 1)), int(rng.integers(0, H - ch + 1))
    return slice(b0, b0 + ch), slice(a0, a0 + cw)


def sample(rng, sc, obj, size, net="normals"):
    """One training sample: (input [4,h,w], target [3,h,w] normals or [1,h,w] disparity, weight [1,h,w])."""
    lin = sc["img"][int(rng.integers(2))].astype(np.float32)
    valid = sc["valid"].astype(np.float32)
    mask = sc["mask"].astype(np.float32) / 255
    sl = crop_box(rng, mask, obj)
    if sl is None:
        return None
    img = camera(rng, lin[sl])
    v, mk = valid[sl], mask[sl]
    w, h = size
    x = torch.cat([resize(img, w, h), resize(mk[..., None], w, h) if obj else torch.zeros(1, h, w)], 0)
    wt = (resize(v[..., None], w, h) > 0.999).float()
    if net == "depth":
        dist = sc["D"][sl].astype(np.float32)
        disp = np.where(v > 0, 1.0 / np.maximum(dist, 1e-3), 0.0).astype(np.float32)
        t = resize(disp[..., None], w, h)
    else:
        t = resize(sc["N"][sl].astype(np.float32), w, h)
        t = t / (t.norm(dim=0, keepdim=True) + 1e-6)
    if obj:
        wt = wt * (1 + 3 * resize(mk[..., None], w, h))
    if rng.random() < 0.5:
        x, t, wt = x.flip(-1), t.flip(-1), wt.flip(-1)
        if net != "depth":
            t = t * torch.tensor([-1.0, 1.0, 1.0]).view(3, 1, 1)
    return x, t, wt


BOXY = {"box", "boxes", "shelf", "table", "chair"}  # as layers_eval.py groups them


def batch(rng, scenes, obj, n, size, net="normals", p=None):
    """n samples from scenes drawn with probabilities p (uniform if None)."""
    out = []
    while len(out) < n:
        s = sample(rng, scenes[int(rng.choice(len(scenes), p=p))], obj, size, net)
        if s is not None:
            out.append(s)
    return [torch.stack(c) for c in zip(*out)]


def loss_fn(pred, target, wt, grad_weight=0.0):
    length = pred.norm(dim=1, keepdim=True)
    cos = (pred * target).sum(1, keepdim=True) / (length + 1e-6)
    l = (1 - cos) + 0.25 * (1 - length).abs()
    total = (l * wt).sum() / wt.sum().clamp(min=1.0)
    if grad_weight > 0:
        d = pred / (length + 1e-6) - target
        wx = wt[..., :, 1:] * wt[..., :, :-1]
        wy = wt[..., 1:, :] * wt[..., :-1, :]
        gx = ((d[..., :, 1:] - d[..., :, :-1]).abs().sum(1, keepdim=True) * wx).sum() / wx.sum().clamp(min=1.0)
        gy = ((d[..., 1:, :] - d[..., :-1, :]).abs().sum(1, keepdim=True) * wy).sum() / wy.sum().clamp(min=1.0)
        total = total + grad_weight * (gx + gy)
    return total


def ssi_normalise(x, wt):
    """x minus its weighted mean, over its weighted mean absolute deviation (per image)."""
    wsum = wt.sum((2, 3), keepdim=True).clamp(min=1.0)
    m = (x * wt).sum((2, 3), keepdim=True) / wsum
    s = ((x - m).abs() * wt).sum((2, 3), keepdim=True) / wsum
    return (x - m) / (s + 1e-4)


def depth_loss(pred, target, wt):
    """Scale- and shift-invariant L1 plus multi-scale gradient matching (module docs)."""
    d = ssi_normalise(pred, wt) - ssi_normalise(target, wt)
    total = (d.abs() * wt).sum() / wt.sum().clamp(min=1.0)
    w = wt
    for k in range(4):
        if k:
            d, w = F.avg_pool2d(d, 2), -F.max_pool2d(-w, 2)  # a pixel counts if all four did
        wx = w[..., :, 1:] * w[..., :, :-1]
        wy = w[..., 1:, :] * w[..., :-1, :]
        gx = ((d[..., :, 1:] - d[..., :, :-1]).abs() * wx).sum() / wx.sum().clamp(min=1.0)
        gy = ((d[..., 1:, :] - d[..., :-1, :]).abs() * wy).sum() / wy.sum().clamp(min=1.0)
        total = total + 0.5 * (gx + gy) / 4
    return total


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--net", default="normals", choices=["normals", "depth"])
    ap.add_argument("--data", nargs="+", default=[os.path.join(HERE, "data", "layers")],
                    help="one or more scene folders, read together")
    ap.add_argument("--ckpt", default=None, help="default training/checkpoints_layers (normals), _depth (depth)")
    ap.add_argument("--init-onnx", default=None,
                    help="start from this exported net when there is no checkpoint (depth: default the shipped "
                         "normals.onnx's body; normals: default scratch; '' for scratch)")
    ap.add_argument("--obj-every", type=int, default=2, help="1 step in K is a scene batch, the rest object crops")
    ap.add_argument("--boxy-weight", type=float, default=1.0, help="draw weight of boxy scenes in object batches")
    ap.add_argument("--grad-weight", type=float, default=0.0, help="normals: weight of the gradient term")
    ap.add_argument("--minutes", type=float, default=50)
    ap.add_argument("--lr", type=float, default=1.5e-3)
    ap.add_argument("--limit", type=int, default=None, help="at most this many scenes per --data folder")
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    a.ckpt = a.ckpt or os.path.join(HERE, "checkpoints_layers" if a.net == "normals" else "checkpoints_depth")
    os.makedirs(a.ckpt, exist_ok=True)
    t_load = time.time()
    scenes = load_scenes(a.data, a.limit)
    print(f"{len(scenes)} scenes loaded in {time.time() - t_load:.0f}s", flush=True)
    net = NormalsNet() if a.net == "normals" else DepthNet()
    if a.init_onnx is None:
        a.init_onnx = os.path.join(HERE, "..", "assets", "models", "normals.onnx") if a.net == "depth" else ""
    loss_of = (lambda p, t, w: loss_fn(p, t, w, a.grad_weight)) if a.net == "normals" else depth_loss
    wts = np.array([a.boxy_weight if sc["kind"] in BOXY else 1.0 for sc in scenes])
    p_obj = wts / wts.sum()
    print(f"{sum(sc['kind'] in BOXY for sc in scenes)} boxy scenes, weight {a.boxy_weight}", flush=True)
    opt = torch.optim.AdamW(net.parameters(), lr=a.lr, weight_decay=1e-4)
    step, log, st = 0, [], None
    last = os.path.join(a.ckpt, "last.pt")
    if a.init_onnx and not os.path.exists(last):
        print(f"body from {a.init_onnx}: {init_from_onnx(net, a.init_onnx)} tensors", flush=True)
    if os.path.exists(last):
        st = torch.load(last, map_location="cpu", weights_only=False)
        net.load_state_dict(st["model"])
        opt.load_state_dict(st["opt"])
        step, log = st["step"], st.get("log", [])
        print(f"resumed at step {step}", flush=True)
    clock = Clock(a.ckpt, a.minutes, st and st.get("clock"))
    print(f"this run: {clock.report()}", flush=True)
    rng = np.random.default_rng([7, step])
    saved, run, first = time.time(), [], step

    def save():
        torch.save({"model": net.state_dict(), "opt": opt.state_dict(), "step": step, "log": log,
                    "arch": {}, "net": a.net, "scenes": len(scenes), "clock": clock.state()}, last + ".tmp")
        os.replace(last + ".tmp", last)

    while clock.running():
        # Cosine from --lr to 5% of it over the run's active minutes (like
        # train.py), after a 100-step warm-up (also after a resume).
        frac = clock.frac()
        lr = a.lr * (0.05 + 0.95 * 0.5 * (1 + np.cos(np.pi * min(frac, 1.0))))
        lr *= min(1.0, (step - first + 1) / 100)
        for g in opt.param_groups:
            g["lr"] = lr
        obj = step % a.obj_every != 0
        # Sizes vary per batch, so the net sees objects and scenes at the
        # scales the app feeds (builtin working size 256: objects ~100-170 px).
        if obj:
            side = int(rng.choice([128, 160, 192, 224]))
            x, t, wt = batch(rng, scenes, obj, max(6, int(12 * (160 / side) ** 2)), (side, side), a.net, p_obj)
        else:
            size = [(256, 192), (320, 224), (224, 160)][int(rng.integers(3))]
            x, t, wt = batch(rng, scenes, obj, max(4, int(8 * 256 * 192 / (size[0] * size[1]))), size, a.net)
        loss = loss_of(net(x), t, wt)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        opt.step()
        run.append(loss.item())
        step += 1
        clock.tick()
        if step % 50 == 0:
            log.append({"step": step, "loss": float(np.mean(run)), "t": clock.active})
            print(f"step {step} loss {np.mean(run):.4f} lr {lr:.2e} {clock.active:.0f}s active", flush=True)
            run = []
        if time.time() - saved > 180:
            save()
            saved = time.time()
    save()
    print(f"stopped at step {step}", flush=True)


if __name__ == "__main__":
    main()
