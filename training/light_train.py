#!/usr/bin/env python3
"""Trains the light-direction network (layers_model.LightNet) on training/data/lights.

Each sample is one scene under one of its lights (training/render/lights.py),
through the layers' random camera pipeline (layers_train.camera: exposure,
white balance, tone curve, sRGB, noise, blur, vignetting, JPEG), so
photographs are in distribution. Then a random crop of 70-100% of the image
with up to 15% aspect change, resized to the batch's size (128-224 px on a
side, multiples of 32, as the app's light working size), and half the
samples mirrored left-right (the direction's x negated): left and right
lights are equally common. The mask plane is 0 (a whole scene, as the
normals net's scene contract).

Loss: 1 - cos(predicted, true direction). The body starts from the shipped
normals net (assets/models/normals.onnx) unless --init-onnx '' says scratch.
Optimiser, schedule, checkpoints and resuming as layers_train.py (AdamW,
cosine over the run's --minutes of active time (clock.py: a rerun resumes
an interrupted run to that total, and a finished one trains nothing), training/checkpoints_light/last.pt
every 3 minutes). No held-out scene is read here: light_eval.py measures
the final checkpoint's export afterwards.

Usage: light_train.py [--minutes 30] [--data training/data/lights]
"""

from __future__ import annotations

import argparse
import glob
import os
import sys
import time

import numpy as np
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from layers_model import LightNet  # noqa: E402
from layers_train import camera, resize  # noqa: E402
from clock import Clock  # noqa: E402
from model import init_from_onnx  # noqa: E402

SIZES = [(192, 128), (160, 128), (192, 160), (224, 160), (128, 128), (128, 192), (224, 128)]


def load_lights(root, limit=None):
    """Every finished scene's images [K,H,W,3] (float16) and directions [K,3]."""
    out = []
    for f in sorted(glob.glob(os.path.join(root, "l*.json")))[:limit]:
        z = np.load(f[:-5] + ".npz")
        out.append((z["img"], z["dir"]))
    return out


def crop(rng, lin, size):
    """A random 70-100% crop with up to 15% aspect change toward `size`'s (W, H) aspect."""
    H, W = lin.shape[:2]
    area = rng.uniform(0.7, 1.0)
    aspect = (size[0] / size[1]) / (W / H) * np.exp(rng.uniform(-0.15, 0.15))
    cw = int(min(W, round(W * np.sqrt(area * aspect))))
    ch = int(min(H, round(H * np.sqrt(area / aspect))))
    x0, y0 = int(rng.integers(0, W - cw + 1)), int(rng.integers(0, H - ch + 1))
    return lin[y0:y0 + ch, x0:x0 + cw]


def sample(rng, scenes, size):
    imgs, dirs = scenes[int(rng.integers(len(scenes)))]
    k = int(rng.integers(len(imgs)))
    lin, d = imgs[k].astype(np.float32), dirs[k].astype(np.float32).copy()
    lin = crop(rng, lin, size)
    if rng.random() < 0.5:
        lin = lin[:, ::-1]
        d[0] = -d[0]
    x = camera(rng, np.ascontiguousarray(lin))
    t = resize(x, size[0], size[1])
    return torch.cat([t, torch.zeros(1, size[1], size[0])], 0), torch.from_numpy(d / np.linalg.norm(d))


def batch(rng, scenes, n, size):
    xs, ds = zip(*(sample(rng, scenes, size) for _ in range(n)))
    return torch.stack(xs), torch.stack(ds)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=os.path.join(HERE, "data", "lights"))
    ap.add_argument("--ckpt", default=os.path.join(HERE, "checkpoints_light"))
    ap.add_argument("--init-onnx", default=os.path.join(HERE, "..", "assets", "models", "normals.onnx"))
    ap.add_argument("--minutes", type=float, default=30)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--batch", type=int, default=24)
    ap.add_argument("--limit", type=int, default=None)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    os.makedirs(a.ckpt, exist_ok=True)
    scenes = load_lights(a.data, a.limit)
    print(f"{len(scenes)} scenes, {sum(len(s[0]) for s in scenes)} images", flush=True)
    net = LightNet()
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
        print(f"body from {a.init_onnx}: {init_from_onnx(net, a.init_onnx)} tensors", flush=True)
    clock = Clock(a.ckpt, a.minutes, st and st.get("clock"))
    print(f"this run: {clock.report()}", flush=True)
    rng = np.random.default_rng([11, step])
    saved, run, first = time.time(), [], step

    def save():
        torch.save({"model": net.state_dict(), "opt": opt.state_dict(), "step": step, "log": log, "arch": {},
                    "scenes": len(scenes), "clock": clock.state()}, last + ".tmp")
        os.replace(last + ".tmp", last)

    while clock.running():
        frac = clock.frac()
        lr = a.lr * (0.05 + 0.95 * 0.5 * (1 + np.cos(np.pi * min(frac, 1.0))))
        lr *= min(1.0, (step - first + 1) / 100)
        for g in opt.param_groups:
            g["lr"] = lr
        size = SIZES[int(rng.integers(len(SIZES)))]
        x, d = batch(rng, scenes, a.batch, size)
        net.train()
        loss = (1 - (net(x) * d).sum(1)).mean()
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        opt.step()
        run.append(loss.item())
        step += 1
        clock.tick()
        if step % 50 == 0:
            deg = float(np.degrees(np.arccos(np.clip(1 - np.mean(run), -1, 1))))
            log.append({"step": step, "loss": float(np.mean(run)), "t": clock.active})
            print(f"step {step} loss {np.mean(run):.4f} (~{deg:.1f} deg) lr {lr:.2e} {clock.active:.0f}s active",
                  flush=True)
            run = []
        if time.time() - saved > 180:
            save()
            saved = time.time()
    save()
    print(f"stopped at step {step}", flush=True)


if __name__ == "__main__":
    main()
