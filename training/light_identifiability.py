#!/usr/bin/env python3
"""How much of the light's direction the "plain" held-out backgrounds can show at all.

The light target of issue #11 (median direction error <= 25 deg) is read on
three held-out sets (LIGHT_MODEL_CARD.md): "props" and "lamps" (rooms with
objects that cast shadows) and "plain", the re-shader's held-out
backgrounds (render/render.py ids 9, 19, ... 299: a textured floor, a back
wall unless a light comes from behind, rarely a side wall; no object, since
the object is what gets pasted). Under a distant light plus a constant
environment, a plane is lit uniformly, so:

  floor only      the image is the same for every direction above the floor
                  (one shading value; strength and ambient are unknown):
                  nothing in it tells the direction;
  floor + wall    mirroring the light across the plane x = 0 (world space,
                  the plane of the floor's and the wall's normals) gives the
                  same image (both planes map to themselves), so a light from
                  the left and its mirror image from the right cannot be told
                  apart; with strength and ambient unknown, the two shading
                  values fix little more than which plane is brighter;
  side wall       only these break the left/right symmetry.

This reads the scene descriptions (render.describe, no rendering) and
prints, per split (select: id % 20 == 9, test: 19), how many backgrounds
are floor only or mirror-symmetric, the angle between light A (the
background's light) and its mirror image, and what a constant guess (the
training lights' mean direction, ids 0-399) scores, next to which the
estimators' plain-set medians (LIGHT_MODEL_CARD.md: classical 55.1 / 41.6,
shipped 45.3 / 44.6 deg) can be read. Measured 2026-12-23 (stop 32):

  select  15 backgrounds: 8 floor only, 7 floor + back wall, 0 side wall;
          mirror angle median 67.2 deg (all but side walls); constant guess 58.0 deg
  test    15 backgrounds: 5 floor only, 7 floor + back wall, 3 side wall;
          mirror angle median 50.7 deg; constant guess 39.9 deg

Usage: light_identifiability.py
"""

from __future__ import annotations

import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "render"))
import render as R  # noqa: E402


def unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def angle(a, b):
    return float(np.degrees(np.arccos(np.clip(unit(a) @ unit(b), -1.0, 1.0))))


def main():
    prior = unit(np.mean([unit(R.describe(i)["la"]["dir_world"]) for i in range(400) if i % 10 != 9], 0))
    print(f"training lights' mean direction (world, ids 0-399 less held out): {np.round(prior, 3).tolist()}")
    for split, rem in (("select", 9), ("test", 19)):
        rows = []
        for i in range(9, 300, 10):
            if i % 20 != rem:
                continue
            d = R.describe(i)
            l = unit(d["la"]["dir_world"])
            mirror = l * np.array([-1.0, 1.0, 1.0])
            kind = "floor" if not d["has_back"] else ("side" if d["side"] else "wall")
            rows.append((i, kind, angle(l, mirror), angle(l, prior)))
        sym = [r[2] for r in rows if r[1] != "side"]
        print(f"{split}: {len(rows)} backgrounds: {sum(r[1] == 'floor' for r in rows)} floor only, "
              f"{sum(r[1] == 'wall' for r in rows)} floor + back wall, {sum(r[1] == 'side' for r in rows)} "
              f"side wall; mirror angle median {np.median(sym):.1f} deg (all but side walls); "
              f"constant guess {np.median([r[3] for r in rows]):.1f} deg")
        for i, kind, m, g in rows:
            print(f"  s{i:05d} {kind:5s} mirror {m:5.1f}  constant guess {g:5.1f}")


if __name__ == "__main__":
    main()
