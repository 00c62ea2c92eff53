"""Procedural object geometry for the re-shading training scenes.

Every object is a list of parts; a part is either a Mitsuba primitive
(`cube`, `sphere`, `cylinder`) with a 4x4 `to_world` matrix, or a triangle mesh
(vertices, normals, uvs, faces) written to a PLY file. All randomness comes from
the `numpy.random.Generator` handed in, so a scene id always gives the same
object. Objects stand on the floor plane y = 0 and are about 1 unit tall.
"""

from __future__ import annotations

import numpy as np


# ---------------------------------------------------------------- transforms
def translate(x, y, z):
    m = np.eye(4)
    m[:3, 3] = [x, y, z]
    return m


def scale(sx, sy, sz):
    return np.diag([sx, sy, sz, 1.0])


def rot_y(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1.0]])


def rot_x(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def box(cx, cy, cz, sx, sy, sz, extra=None):
    """Axis-aligned box centred at (cx,cy,cz) with full sizes (sx,sy,sz).
    Mitsuba's cube spans [-1,1]^3."""
    m = translate(cx, cy, cz) @ (extra if extra is not None else np.eye(4)) @ scale(sx / 2, sy / 2, sz / 2)
    return {"kind": "cube", "to_world": m}


def cyl(x, y0, z, r, h):
    """Vertical cylinder (Mitsuba's runs along +z from 0 to 1, open ends)."""
    m = translate(x, y0, z) @ rot_x(-np.pi / 2) @ scale(r, r, h)
    return {"kind": "cylinder", "to_world": m}


def sphere(x, y, z, r):
    return {"kind": "sphere", "to_world": translate(x, y, z) @ scale(r, r, r)}


# ---------------------------------------------------------------- meshes
def _normals(v, f):
    n = np.zeros_like(v)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-12
    return n


def lathe(profile, segments=64):
    """Surface of revolution of a 2D polyline profile [(r, y), ...] about +y.
    A profile that goes out, up, and back in describes a cup/bowl with walls."""
    p = np.asarray(profile, float)
    m = len(p)
    ang = np.linspace(0, 2 * np.pi, segments + 1)
    v, uv = [], []
    for j, a in enumerate(ang):
        for i, (r, y) in enumerate(p):
            v.append([r * np.cos(a), y, r * np.sin(a)])
            uv.append([j / segments, i / (m - 1)])
    v, uv = np.array(v), np.array(uv)
    f = []
    for j in range(segments):
        for i in range(m - 1):
            a = j * m + i
            b = (j + 1) * m + i
            f.append([a, a + 1, b])
            f.append([b, a + 1, b + 1])
    f = np.array(f, dtype=np.int64)
    # Orientation: make the outer wall's normals point outward.
    n = _normals(v, f)
    return {"kind": "mesh", "v": v, "n": n, "uv": uv, "f": f, "two_sided": True}


def uv_sphere(rows=48, cols=96):
    th = np.linspace(0, np.pi, rows + 1)
    ph = np.linspace(0, 2 * np.pi, cols + 1)
    T, P = np.meshgrid(th, ph, indexing="ij")
    d = np.stack([np.sin(T) * np.cos(P), np.cos(T), np.sin(T) * np.sin(P)], -1).reshape(-1, 3)
    uv = np.stack([P / (2 * np.pi), T / np.pi], -1).reshape(-1, 2)
    f = []
    for i in range(rows):
        for j in range(cols):
            a = i * (cols + 1) + j
            b = a + cols + 1
            f.append([a, b, a + 1])
            f.append([a + 1, b, b + 1])
    return d, uv, np.array(f, dtype=np.int64)


def blob(rng):
    """Organic shape: a sphere displaced by a few random low-frequency waves."""
    d, uv, f = uv_sphere()
    r = np.ones(len(d))
    for _ in range(rng.integers(3, 7)):
        k = rng.normal(size=3)
        k /= np.linalg.norm(k)
        freq = rng.uniform(1.0, 4.0)
        r += rng.uniform(0.05, 0.25) / freq ** 0.5 * np.sin(freq * (d @ k) * np.pi + rng.uniform(0, 6.3))
    r = np.clip(r, 0.45, None)
    stretch = np.array([rng.uniform(0.6, 1.3), rng.uniform(0.7, 1.6), rng.uniform(0.6, 1.3)])
    v = d * r[:, None] * stretch
    v[:, 1] -= v[:, 1].min()
    v /= v[:, 1].max()
    n = _normals(v, f)
    if np.mean(np.sum(n * (v - v.mean(0)), 1)) < 0:  # wind the faces outward (one-sided BSDF)
        f = f[:, ::-1].copy()
        n = _normals(v, f)
    return {"kind": "mesh", "v": v, "n": n, "uv": uv, "f": f, "two_sided": False}


def torus(rng):
    R, r = rng.uniform(0.3, 0.45), rng.uniform(0.08, 0.18)
    a = np.linspace(0, 2 * np.pi, 25)
    prof = [(R + r * np.cos(t), r + r * np.sin(t)) for t in a]
    return lathe(prof, 64)


def write_ply(path, mesh, to_world):
    """Binary little-endian PLY with normals and uvs, transformed to world."""
    v = mesh["v"] @ to_world[:3, :3].T + to_world[:3, 3]
    nm = np.linalg.inv(to_world[:3, :3]).T
    n = mesh["n"] @ nm.T
    n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-12
    uv = mesh["uv"]
    f = mesh["f"]
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {len(v)}\n"
        "property float x\nproperty float y\nproperty float z\n"
        "property float nx\nproperty float ny\nproperty float nz\n"
        "property float u\nproperty float v\n"
        f"element face {len(f)}\n"
        "property list uchar int vertex_indices\nend_header\n"
    )
    vert = np.concatenate([v, n, uv], 1).astype("<f4")
    faces = np.zeros(len(f), dtype=[("c", "u1"), ("i", "<i4", 3)])
    faces["c"] = 3
    faces["i"] = f
    with open(path, "wb") as fh:
        fh.write(header.encode())
        fh.write(vert.tobytes())
        fh.write(faces.tobytes())


# ---------------------------------------------------------------- objects
def make_object(rng):
    """Returns (kind name, list of parts). Parts are in object space, on y=0."""
    kind = rng.choice(
        ["box", "boxes", "table", "chair", "shelf", "cup", "bowl", "vase", "blob", "blob", "spheres", "torus", "lamp"],
    )
    parts = []
    if kind == "box":
        sx, sy, sz = rng.uniform(0.4, 1.0, 3)
        parts.append(box(0, sy / 2, 0, sx, sy, sz))
    elif kind == "boxes":
        y = 0.0
        for _ in range(rng.integers(2, 4)):
            sx, sy, sz = rng.uniform(0.25, 0.7, 3)
            parts.append(box(rng.uniform(-0.15, 0.15), y + sy / 2, rng.uniform(-0.15, 0.15), sx, sy, sz,
                             rot_y(rng.uniform(0, np.pi))))
            y += sy
    elif kind == "table":
        w, d, h = rng.uniform(0.7, 1.2), rng.uniform(0.5, 0.9), rng.uniform(0.5, 0.8)
        t = rng.uniform(0.04, 0.1)
        parts.append(box(0, h - t / 2, 0, w, t, d))
        r = rng.uniform(0.025, 0.06)
        round_legs = rng.random() < 0.5
        for sx in (-1, 1):
            for sz in (-1, 1):
                x, z = sx * (w / 2 - 2 * r), sz * (d / 2 - 2 * r)
                parts.append(cyl(x, 0, z, r, h - t) if round_legs else box(x, (h - t) / 2, z, 2 * r, h - t, 2 * r))
    elif kind == "chair":
        w, h = rng.uniform(0.45, 0.6), rng.uniform(0.4, 0.5)
        t, r = 0.05, 0.03
        parts.append(box(0, h, 0, w, t, w))
        parts.append(box(0, h + rng.uniform(0.3, 0.5) / 2, -w / 2 + t / 2, w, rng.uniform(0.3, 0.5), t))
        for sx in (-1, 1):
            for sz in (-1, 1):
                parts.append(box(sx * (w / 2 - r), (h - t / 2) / 2, sz * (w / 2 - r), 2 * r, h - t / 2, 2 * r))
    elif kind == "shelf":
        w, h, d = rng.uniform(0.6, 1.0), rng.uniform(0.8, 1.2), rng.uniform(0.3, 0.45)
        t = 0.04
        parts += [box(-w / 2 + t / 2, h / 2, 0, t, h, d), box(w / 2 - t / 2, h / 2, 0, t, h, d),
                  box(0, h / 2, -d / 2 + t / 2, w, h, t)]
        n = rng.integers(2, 5)
        for i in range(n + 1):
            parts.append(box(0, t / 2 + i * (h - t) / n, 0, w, t, d))
        if rng.random() < 0.6:
            parts.append(sphere(rng.uniform(-0.2, 0.2) * w, (h - t) / n + 0.1 + t, 0, 0.1))
    elif kind in ("cup", "bowl", "vase"):
        th = rng.uniform(0.02, 0.05)
        if kind == "cup":
            r, h = rng.uniform(0.25, 0.4), rng.uniform(0.5, 0.9)
            outer = [(0.0, 0.0), (r * 0.9, 0.0), (r, 0.05), (r, h)]
        elif kind == "bowl":
            r, h = rng.uniform(0.45, 0.65), rng.uniform(0.3, 0.45)
            a = np.linspace(0, np.pi / 2, 12)
            outer = [(0.0, 0.0)] + [(r * 0.4 + r * 0.6 * np.sin(t), h * (1 - np.cos(t))) for t in a]
        else:
            h = rng.uniform(0.8, 1.1)
            ys = np.linspace(0, h, 14)
            r0, r1 = rng.uniform(0.2, 0.3), rng.uniform(0.08, 0.15)
            outer = [(0.0, 0.0)] + [(r1 + (r0 - r1) * np.sin(np.pi * (y / h) ** 0.8) + 0.05, y) for y in ys]
        inner = [(max(rr - th, 0.0), max(yy, th)) for rr, yy in reversed(outer[1:])]
        prof = outer + [(outer[-1][0] - th / 2, outer[-1][1] + th / 2)] + inner + [(0.0, th)]
        parts.append(lathe(prof))
    elif kind == "blob":
        parts.append(blob(rng))
    elif kind == "spheres":
        n = rng.integers(1, 4)
        for i in range(n):
            r = rng.uniform(0.2, 0.45)
            parts.append(sphere(rng.uniform(-0.4, 0.4), r, rng.uniform(-0.3, 0.3), r))
    elif kind == "torus":
        m = torus(rng)
        if rng.random() < 0.5:  # standing ring
            R = np.max(m["v"][:, 0])
            m["v"] = (m["v"] - [0, 0, 0]) @ rot_x(np.pi / 2)[:3, :3].T + [0, R, 0]
            m["n"] = m["n"] @ rot_x(np.pi / 2)[:3, :3].T
        parts.append(m)
    elif kind == "lamp":
        h = rng.uniform(0.7, 1.1)
        parts.append(cyl(0, 0, 0, rng.uniform(0.15, 0.25), 0.04))
        parts.append(cyl(0, 0.04, 0, 0.02, h))
        parts.append(lathe([(0.08, h + 0.1), (0.1, h + 0.1), (0.28, h - 0.2), (0.26, h - 0.2)], 48))
    return str(kind), parts
