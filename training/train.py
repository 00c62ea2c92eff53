#!/usr/bin/env python3
"""Trains the re-shading network (model.py) on training/data/samples/train.

Losses (paper §4.2, unit weights): L = L_s + L_i + L_sg + L_ig with
  L_s  = MSE(S^, S)                shading, linear, decomposition units
  L_i  = MSE(A S^, A S)            reconstructed image (the app's albedo A)
  L_sg = sum_m MSE(grad S^_m, grad S_m)     m = 4 scales (2x average pooling)
  L_ig = sum_m MSE(grad I^_m, grad I_m)
Every MSE is taken over the loss region only: the object mask (> 0.01)
dilated by 4 px (the app only uses the result inside the mask; the small ring
gives the net the contact with its surroundings), times the target's valid
pixels. S^ = 1/x - 1 (x the net's inverse shading), S^ and S capped at 10 in
the losses.

Augmentation: random 160x160 windows (--crop) (edge-replicated padding where the crop is
smaller) that keep the mask's centre inside, horizontal flips (normals' x
channel flipped with the image: nx -> -nx, i.e. channel 5 -> 1 - channel 5),
and an exposure factor f = exp(U(-0.5, 0.5)) applied to every shading in the
sample alike (A*S~ and S~ of the input, the target S): the decomposition's
shading units differ from photo to photo, and the refinement should not
depend on them. With probability 0.5 (--bg-patch) a random box of the
background's shading (not near the object) is darkened or brightened by
0.05-3x, the target unchanged (bg_patch: decomposition errors of photos).

Optimiser: AdamW (weight decay 1e-4), gradient-norm clip 1. Learning rate: cosine decay from --lr to 5% of it over the run's --minutes of active time
(clock.py: a rerun resumes an interrupted run to that total; a finished one trains nothing).

Speed: ~0.2 s per step (batch 12, 160x160) on 2 idle cores. Run it alone:
with the renderer or a build on the same cores, PyTorch's OpenMP threads
spin against each other and a step took ~3.6 s (the first model's run).

Checkpoints: training/checkpoints/last.pt every few minutes (model, optimiser,
step, data seen) and best.pt (lowest ratio of validation shading MSE, net /
Lambertian, on the "select" half of the held-out scenes, id % 20 == 9; the
"test" half is left to eval.py); a new run resumes from last.pt. New samples written by prepare.py meanwhile are picked up every
--val-every (100) steps.

Usage: train.py [--minutes 50] [--batch 12] [--crop 160] [--lr 1e-3] [--data DIR] [--ckpt DIR]
                [--init CKPT | --init-onnx MODEL]
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from clock import Clock  # noqa: E402
from model import ReshadeNet, init_from_onnx, light_set_of, param_count, widen_inputs, with_light_set  # noqa: E402

CROP = 160
EXPOSURE = 0.5  # log-range of the exposure augmentation
BG_PATCH = 0.5  # probability of the background-patch augmentation (bg_patch)


def load_sample(path):
    """A sample's input (the app's nine channels + light_set from its variant,
    model.py), target, albedo and valid mask."""
    z = np.load(path)
    x = with_light_set(z["input"].astype(np.float16), light_set_of(z["variant"]))
    t = z["target"].astype(np.float16)
    a = z["albedo"].astype(np.float16)
    v = z["valid"].astype(bool)
    return x, t, a, v


def is_select(path):
    """Held-out samples used for choosing the checkpoint: scene id % 20 == 9
    (eval.py's "select" split; the "test" half, id % 20 == 19, is never read here)."""
    return int(os.path.basename(path)[1:6]) % 20 == 9


class Data:
    def __init__(self, folder, keep=None, bg_patch=0.0):
        self.folder = folder
        self.bg_patch = bg_patch
        self.keep = keep or (lambda _p: True)
        self.items = {}
        self.refresh()

    def refresh(self):
        for p in sorted(glob.glob(os.path.join(self.folder, "*.npz"))):
            if p not in self.items and self.keep(p):
                try:
                    self.items[p] = load_sample(p)
                except Exception as ex:  # partially written file: next time
                    print(f"skip {p}: {ex}", flush=True)
        self.keys = sorted(self.items)
        return len(self.keys)

    def probabilities(self, weights):
        """Per-sample draw probabilities for `weights` (None: uniform), cached
        until the sample list or the weights change."""
        if not weights:
            return None
        key = (len(self.keys), tuple(sorted(weights.items())))
        if getattr(self, "_p_key", None) != key:
            w = np.array([weights.get(os.path.basename(k)[7:8], 1.0) for k in self.keys])
            self._p, self._p_key = w / w.sum(), key
        return self._p

    def batch(self, rng, n, crop=CROP, weights=None):
        """n random windows; `weights` maps a sample variant (a, b, x) to its
        relative sampling weight (default: all 1)."""
        xs, ts, als, ms = [], [], [], []
        p = self.probabilities(weights)
        for _ in range(n):
            x, t, a, v = self.items[self.keys[rng.choice(len(self.keys), p=p)]]
            x, t, a, v = window(rng, x, t, a, v, crop)
            if rng.random() < 0.5:
                x, t, a, v = x[:, :, ::-1], t[:, :, ::-1], a[:, :, ::-1], v[:, :, ::-1]
                x = x.copy()
                x[5] = 1.0 - x[5]
            x, t = exposure(x, t, float(np.exp(rng.uniform(-EXPOSURE, EXPOSURE))))
            if rng.random() < self.bg_patch:
                x = bg_patch(rng, x)
            xs.append(np.ascontiguousarray(x, dtype=np.float32))
            ts.append(np.ascontiguousarray(t, dtype=np.float32))
            als.append(np.ascontiguousarray(a, dtype=np.float32))
            ms.append(np.ascontiguousarray(v))
        return (torch.from_numpy(np.stack(xs)), torch.from_numpy(np.stack(ts)), torch.from_numpy(np.stack(als)),
                torch.from_numpy(np.stack(ms)))


def exposure(x, t, f):
    """All shadings of a sample times f: channels 1-3 (A*S~) scale, the inverse
    shadings x[4] = 1/(1+S~) and t = 1/(1+S) become 1/(1+f S)."""
    x = x.astype(np.float32)  # a copy
    t = t.astype(np.float32)
    x[1:4] *= f
    x[4] = 1.0 / (1.0 + f * (1.0 / np.maximum(x[4], 1e-4) - 1.0))
    t = 1.0 / (1.0 + f * (1.0 / np.maximum(t, 1e-4) - 1.0))
    return x, t


def bg_patch(rng, x, keep_out=8):
    """Darkens or brightens a random box of the background's shading (not
    within `keep_out` px of the object), A*S~ with it; the target is unchanged.

    The classical decomposition of a photograph leaves dark or bright
    materials (a black cabinet, a white wall) in the background's shading,
    far outside what the renders show (their background shading stays within
    ~0.7-1.5x its median; the shared lamp photo's crop has a fifth at 0.08x),
    and a net trained without this read such a region as a deep shadow and
    darkened the object six-fold. The object's true shading does not depend
    on them."""
    _, h, w = x.shape
    x = x.copy()
    bh, bw = int(rng.integers(h // 4, h + 1)), int(rng.integers(w // 4, w + 1))
    y0, x0 = int(rng.integers(0, h - bh + 1)), int(rng.integers(0, w - bw + 1))
    near = F.max_pool2d(torch.from_numpy((x[0] > 0.01).astype(np.float32))[None, None], 2 * keep_out + 1,
                        stride=1, padding=keep_out)[0, 0].numpy() > 0
    box = np.zeros((h, w), bool)
    box[y0:y0 + bh, x0:x0 + bw] = True
    box &= ~near
    f = float(np.exp(rng.uniform(np.log(0.05), np.log(3.0))))
    s = 1.0 / np.maximum(x[4], 1e-4) - 1.0
    x[4] = np.where(box, 1.0 / (1.0 + f * s), x[4])
    x[1:4] = np.where(box, x[1:4] * f, x[1:4])
    return x


def window(rng, x, t, a, v, crop):
    """A crop x crop window containing the mask's centre; edge-pads small crops."""
    _, h, w = x.shape
    ph, pw = max(0, crop - h), max(0, crop - w)
    if ph or pw:
        top, left = rng.integers(ph + 1), rng.integers(pw + 1)
        pad = ((0, 0), (top, ph - top), (left, pw - left))
        x, t, a = (np.pad(q, pad, mode="edge") for q in (x, t, a))
        v = np.pad(v, pad, mode="constant")
        h, w = h + ph, w + pw
    ys, xs = np.nonzero(x[0] > 0.5)
    cy, cx = (int(ys.mean()), int(xs.mean())) if len(ys) else (h // 2, w // 2)
    y0 = rng.integers(max(0, cy - crop + 1), min(h - crop, cy) + 1) if h > crop else 0
    x0 = rng.integers(max(0, cx - crop + 1), min(w - crop, cx) + 1) if w > crop else 0
    sl = (slice(None), slice(y0, y0 + crop), slice(x0, x0 + crop))
    return x[sl], t[sl], a[sl], v[sl]


def loss_region(x, valid, dilate=4):
    m = (x[:, 0:1] > 0.01).float()
    m = F.max_pool2d(m, 2 * dilate + 1, stride=1, padding=dilate)
    return m * valid.float()


def wmse(a, b, w):
    return ((a - b) ** 2 * w).sum() / (w.sum() * a.shape[1] + 1e-6)


def grad_loss(p, t, w, scales=4):
    total = 0.0
    for m in range(scales):
        if m:
            p, t = F.avg_pool2d(p, 2), F.avg_pool2d(t, 2)
            w = (F.avg_pool2d(w, 2) > 0.999).float()
        dxp, dxt = p[..., :, 1:] - p[..., :, :-1], t[..., :, 1:] - t[..., :, :-1]
        dyp, dyt = p[..., 1:, :] - p[..., :-1, :], t[..., 1:, :] - t[..., :-1, :]
        wx = w[..., :, 1:] * w[..., :, :-1]
        wy = w[..., 1:, :] * w[..., :-1, :]
        total = total + wmse(dxp, dxt, wx) + wmse(dyp, dyt, wy)
    return total


def decode(inv, cap=10.0):
    """S = 1/x - 1, capped at `cap` (x >= 1/(1+cap)): a few rendered scenes reach
    S ~ 50 and would otherwise dominate every batch's squared errors."""
    return 1.0 / inv.clamp(min=1.0 / (1.0 + cap)) - 1.0


def losses(net, x, t, a, v):
    w = loss_region(x, v)
    p = net(x)
    sp, st = decode(p), decode(t)
    ip, it = a * sp, a * st
    ls = wmse(sp, st, w)
    li = wmse(ip, it, w)
    lsg = grad_loss(sp, st, w)
    lig = grad_loss(ip, it, w)
    return ls + li + lsg + lig, {"s": ls.item(), "i": li.item(), "sg": lsg.item(), "ig": lig.item()}


@torch.no_grad()
def validate(net, val, max_items=200):
    """Shading MSE inside the mask (mask > 0.5, valid) on whole val crops,
    edge-padded to multiples of 32 like the app, for the net and the Lambertian input."""
    net.eval()
    se_n = se_l = cnt = 0.0
    for k in val.keys[:max_items]:
        x, t, a, v = (torch.from_numpy(q.astype(np.float32))[None] for q in val.items[k])
        _, _, h, w = x.shape
        H, W = -(-h // 32) * 32, -(-w // 32) * 32
        xp = F.pad(x, (0, W - w, 0, H - h), mode="replicate")
        p = net(xp)[..., :h, :w]
        m = ((x[:, 0:1] > 0.5) & (v > 0.5)).float()
        st = decode(t, 1e3)
        se_n += (((decode(p, 1e3) - st) ** 2) * m).sum().item()
        se_l += (((decode(x[:, 4:5], 1e3) - st) ** 2) * m).sum().item()
        cnt += m.sum().item()
    net.train()
    return se_n / max(cnt, 1), se_l / max(cnt, 1)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=os.path.join(HERE, "data", "samples"))
    ap.add_argument("--ckpt", default=os.path.join(HERE, "checkpoints"))
    ap.add_argument("--minutes", type=float, default=50)
    ap.add_argument("--batch", type=int, default=12)
    ap.add_argument("--crop", type=int, default=CROP, help="training window (multiple of 32)")
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--weight-decay", type=float, default=1e-4, help="AdamW's decoupled weight decay")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--val-every", type=int, default=250)
    ap.add_argument("--max-steps", type=int, default=10 ** 9)
    ap.add_argument("--init", default="", help="start a new run from this checkpoint's weights "
                    "(a nine-input checkpoint is widened with zero weights on light_set)")
    ap.add_argument("--init-onnx", default="", help="start a new run from an exported model's weights "
                    "(e.g. the shipped assets/models/reshade.onnx: fine-tuning on new inputs)")
    ap.add_argument("--bg-patch", type=float, default=BG_PATCH, help="probability of the background-patch "
                    "augmentation (bg_patch; 0 turns it off)")
    ap.add_argument("--variant-weights", default="", help="sampling weights per variant, e.g. b=2 (default all 1)")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    os.makedirs(a.ckpt, exist_ok=True)
    train = Data(os.path.join(a.data, "train"), bg_patch=a.bg_patch)
    val = Data(os.path.join(a.data, "val"), keep=is_select)
    print(f"train samples {len(train.keys)}, val samples {len(val.keys)}", flush=True)
    net = ReshadeNet()
    opt = torch.optim.AdamW(net.parameters(), lr=a.lr, weight_decay=a.weight_decay)
    step, seconds, best, clock_state = 0, 0.0, float("inf"), None
    last = os.path.join(a.ckpt, "last.pt")
    if os.path.exists(last):
        st = torch.load(last, map_location="cpu", weights_only=False)
        net.load_state_dict(st["model"])
        opt.load_state_dict(st["opt"])
        step, seconds, best = st["step"], st["seconds"], st.get("best", best)
        clock_state = st.get("clock")
        print(f"resumed at step {step} ({seconds / 60:.1f} min trained), best val {best:.5f}", flush=True)
    elif a.init_onnx:
        print(f"initialised from {a.init_onnx}: {init_from_onnx(net, a.init_onnx)} tensors", flush=True)
    elif a.init:
        state = torch.load(a.init, map_location="cpu", weights_only=False)["model"]
        if state["enc.0.0.conv.weight"].shape[1] != net.enc[0][0].conv.weight.shape[1]:
            state = widen_inputs(state, state["enc.0.0.conv.weight"].shape[1])
        net.load_state_dict(state)
        print(f"initialised from {a.init}", flush=True)
    for g in opt.param_groups:
        g["lr"] = a.lr
    print(f"params {param_count(net)}", flush=True)
    rng = np.random.default_rng(step + 12345)
    weights = {k: float(v) for k, v in (kv.split("=") for kv in a.variant_weights.split(",") if kv)}
    t_start = time.time()
    clock = Clock(a.ckpt, a.minutes, clock_state)
    print(f"this run: {clock.report()}", flush=True)
    t_ckpt = time.time()
    hist = []

    def save(path, extra=None):
        st = {"model": net.state_dict(), "opt": opt.state_dict(), "step": step,
              "seconds": seconds + time.time() - t_start, "best": best, "arch": {}, "clock": clock.state(),
              "train_samples": len(train.keys), "val_samples": len(val.keys)}
        if extra:
            st.update(extra)
        torch.save(st, path + ".tmp")
        os.replace(path + ".tmp", path)

    while clock.running() and step < a.max_steps:
        frac = clock.frac()
        for g in opt.param_groups:
            g["lr"] = a.lr * (0.05 + 0.95 * 0.5 * (1.0 + np.cos(np.pi * min(frac, 1.0))))
        x, t, al, v = train.batch(rng, a.batch, a.crop, weights)
        loss, parts = losses(net, x, t, al, v)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        opt.step()
        step += 1
        clock.tick()
        hist.append(loss.item())
        if step % 20 == 0:
            print(f"step {step} loss {np.mean(hist[-20:]):.5f} " + " ".join(f"{k} {v:.4f}" for k, v in parts.items())
                  + f" | {clock.active / 60:.1f} active min", flush=True)
        if step % a.val_every == 0:
            if len(val.keys):
                vn, vl = validate(net, val)
                print(f"VAL step {step}: net shading MSE {vn:.5f}, lambertian {vl:.5f}, ratio {vn / vl:.3f}",
                      flush=True)
                with open(os.path.join(a.ckpt, "val_log.jsonl"), "a") as fh:
                    fh.write(json.dumps({"step": step, "net": vn, "lambertian": vl,
                                         "train_samples": len(train.keys)}) + "\n")
                if vn / vl < best:  # ratio: the val set grows while prepare runs
                    best = vn / vl
                    save(os.path.join(a.ckpt, "best.pt"), {"val_net": vn, "val_lambertian": vl})
            train.refresh()
            val.refresh()
            print(f"data: train {len(train.keys)}, val {len(val.keys)}", flush=True)
        if time.time() - t_ckpt > 180:
            save(last)
            t_ckpt = time.time()
    save(last)
    print(f"stopped at step {step}", flush=True)


if __name__ == "__main__":
    main()
