#!/usr/bin/env python3
"""Writes the fuzz targets' seed corpora into fuzz/seeds/<target>/ (committed).

Small files in every format each loader accepts, made from the project's
own fixtures: tiny images in each format and bit depth, masks, a project
file and an autosave-shaped one, light records, the README's config, and the
ONNX fixtures of tests/fixtures/models. Needs Pillow (training/.venv has it);
the EXR seed is copied from a `relight harmonize --layers` run when
RELIGHT_LAYERS points at one (else skipped).

Usage: python fuzz/make_seeds.py
"""

import io
import json
import os
import shutil
import sys

from PIL import Image

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
SEEDS = os.path.join(HERE, "seeds")


def put(target, name, data):
    d = os.path.join(SEEDS, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())


def img_bytes(im, fmt, **kw):
    b = io.BytesIO()
    im.save(b, fmt, **kw)
    return b.getvalue()


def main():
    rgb = Image.new("RGB", (9, 7))
    rgb.putdata([(x * 28 % 256, y * 36 % 256, (x * y * 5) % 256) for y in range(7) for x in range(9)])
    rgba = rgb.convert("RGBA")
    rgba.putalpha(Image.new("L", (9, 7), 200))
    grey = rgb.convert("L")
    g16 = Image.new("I;16", (5, 4))
    g16.putdata([i * 3000 for i in range(20)])
    for name, data in [
        ("rgb.png", img_bytes(rgb, "PNG")), ("rgba.png", img_bytes(rgba, "PNG")),
        ("grey.png", img_bytes(grey, "PNG")), ("grey16.png", img_bytes(g16, "PNG")),
        ("rgb.jpg", img_bytes(rgb, "JPEG", quality=80)), ("grey.jpg", img_bytes(grey, "JPEG")),
        ("rgb.tif", img_bytes(rgb, "TIFF")), ("rgba.webp", img_bytes(rgba, "WEBP", lossless=True)),
        ("rgb.webp", img_bytes(rgb, "WEBP", quality=70)),
    ]:
        put("decode_image", name, data)
    exr = os.environ.get("RELIGHT_LAYERS")
    if exr and os.path.exists(os.path.join(exr, "shadow.exr")):
        shutil.copy(os.path.join(exr, "shadow.exr"), os.path.join(SEEDS, "decode_image", "grey.exr"))
    mask = Image.new("L", (9, 7), 0)
    mask.paste(255, (2, 2, 7, 5))
    alpha = Image.new("RGBA", (9, 7), (255, 255, 255, 0))
    alpha.paste((255, 255, 255, 255), (3, 1, 6, 6))
    for name, data in [("mask.png", img_bytes(mask, "PNG")), ("alpha.png", img_bytes(alpha, "PNG")),
                       ("mask.jpg", img_bytes(mask, "JPEG")), ("mask_rgb.png", img_bytes(mask.convert("RGB"), "PNG"))]:
        put("decode_mask", name, data)
    light = {"direction": [0.3, 0.8, 0.52], "strength": 0.9, "ambient": 0.25,
             "color": [1.1, 0.98, 0.85], "ambient_color": [0.9, 1.0, 1.2]}
    put("light_json", "light.json", json.dumps(light))
    put("light_json", "old.json", json.dumps({k: light[k] for k in ("direction", "strength", "ambient")}))
    albedo = {"white_balance": [1.05, 0.98, 0.95], "curve": 1.1, "exposure": 0.3,
              "saturation": 1.2, "pivot": 0.4}
    put("albedo_edit", "edit.json", json.dumps(albedo))
    put("albedo_edit", "layers.json", json.dumps({"crop": {"x": 0, "y": 0, "width": 4, "height": 4},
                                                  "albedo_edit": albedo, "light_origin": "set"}))
    edit = {
        "placement": {"center": [210.0, 140.0], "scale": 0.8},
        "light": {"direction": [0.3, 0.8, 0.52], "strength": 0.9, "ambient": 0.25,
                  "color": [1.0, 0.9, 0.8], "ambient_color": [1.0, 1.0, 1.0]},
        "albedo": {"auto": True, "auto_strength": 0.5, "exposure": 0.0, "saturation": 1.0,
                   "temperature": 0.0, "tint": 0.0, "curve": 1.0},
        "reshading": True,
        "shadow": {"enabled": True, "opacity": 0.7, "softness": 1.0},
    }
    project = {"version": 1, "background": "/tmp/bg.png", "object": None, "mask": None, "edit": edit,
               "light_origin": "set"}
    put("project_file", "full.relight.json", json.dumps(project, indent=1))
    old = dict(project, edit={k: v for k, v in edit.items() if k != "shadow"})
    del old["light_origin"]
    put("project_file", "old.relight.json", json.dumps(old))
    put("config_toml", "relight.toml", """backend = "tract"

[models.normals]
path = "models/normals.onnx"
convention = "opencv"
size = 512
tile = 512
overlap = 32

[models.depth]
path = "none"
normals_from_depth = true

[models.reshade]
path = "classical"
""")
    put("config_toml", "empty.toml", "")
    models = os.path.join(ROOT, "tests", "fixtures", "models")
    for f in sorted(os.listdir(models)):
        if f.endswith(".onnx"):
            for t in ("onnx_model_tract", "onnx_model_ort"):
                os.makedirs(os.path.join(SEEDS, t), exist_ok=True)
                shutil.copy(os.path.join(models, f), os.path.join(SEEDS, t, f))
    print(f"seeds in {SEEDS}", file=sys.stderr)


if __name__ == "__main__":
    main()
