//! Deterministic synthetic scenes with ground truth (albedo, shading, normals,
//! object mask, light) for tests and benchmarks of the estimators.
//!
//! Each scene is rendered analytically with an orthographic camera looking
//! down at a floor (pitch 20..45 degrees, seeded) that meets a back wall facing
//! the viewer at a horizontal junction; one object ([`SceneKind`]) stands on
//! the floor. Shading is Lambertian without shadows, `S = max(n . l, 0) + c`
//! (DESIGN §1), and `image = albedo * shading` exactly. Albedo is piecewise
//! constant coloured patches (Voronoi cells, checker tiles; some patches share
//! a chromaticity and differ only in brightness) times a gentle smooth
//! variation, in [0.02, 0.95]. Geometry is found by sphere tracing signed
//! distance functions; the mask is antialiased by 4x4 supersampling on the
//! silhouette while every other layer uses the pixel centre.

use glam::Vec3;
use rayon::prelude::*;

use crate::buffer::{Image, Normals, Plane, Rgb};

/// The object standing on the floor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SceneKind {
    /// A sphere resting on the floor.
    Sphere,
    /// A cube with slightly rounded edges, turned about the vertical axis.
    Box,
    /// An upright capped cylinder (curved side and a flat top).
    Cylinder,
    /// An upright ring facing the viewer, with the background seen through its hole.
    Torus,
    /// A smooth union of four spheres (an irregular blob).
    Blob,
}

impl SceneKind {
    /// Every kind, in a fixed order.
    pub const ALL: [SceneKind; 5] = [
        SceneKind::Sphere,
        SceneKind::Box,
        SceneKind::Cylinder,
        SceneKind::Torus,
        SceneKind::Blob,
    ];
}

/// A rendered scene and its ground-truth layers (all the same size).
#[derive(Clone, Debug)]
pub struct Scene {
    /// Which object stands on the floor.
    pub kind: SceneKind,
    /// Linear RGB, `albedo * shading` per channel (may exceed 1).
    pub image: Rgb,
    /// Reflectance in [0.02, 0.95].
    pub albedo: Rgb,
    /// `max(n . l, 0) + ambient`.
    pub shading: Plane,
    /// Camera-space unit normals (x right, y up, z toward the viewer).
    pub normals: Normals,
    /// Soft coverage of the object in \[0,1\] (antialiased silhouette).
    pub mask: Plane,
    /// The directional light (its length is the strength).
    pub light: Vec3,
    /// The ambient term.
    pub ambient: f32,
}

/// A small deterministic generator (splitmix64), so scenes need no dependency.
#[derive(Clone, Debug)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator started from `seed`.
    #[must_use]
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.next_f32()
    }
}

/// HSV (all in \[0,1\]) to RGB.
fn hsv(h: f32, s: f32, v: f32) -> [f32; 3] {
    let h6 = (h.fract() * 6.0).max(0.0);
    let i = h6.floor() as i32 % 6;
    let f = h6 - h6.floor();
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    match i {
        0 => [v, t, p],
        1 => [q, v, p],
        2 => [p, v, t],
        3 => [p, q, v],
        4 => [t, p, v],
        _ => [v, p, q],
    }
}

/// `n` albedo colours; about a third reuse an earlier colour's chromaticity at
/// another brightness (edges that only a luminance cue can see).
fn palette(rng: &mut SplitMix64, n: usize) -> Vec<[f32; 3]> {
    let mut out: Vec<[f32; 3]> = Vec::with_capacity(n);
    for i in 0..n {
        if i > 0 && rng.next_f32() < 0.33 {
            let j = (rng.next_u64() % i as u64) as usize;
            let k = if rng.next_f32() < 0.5 {
                rng.range(0.45, 0.7)
            } else {
                rng.range(1.3, 1.8)
            };
            let c = out[j];
            let m = c[0].max(c[1]).max(c[2]).max(1e-3);
            let k = k.min(0.92 / m);
            out.push([c[0] * k, c[1] * k, c[2] * k]);
        } else {
            out.push(hsv(
                rng.next_f32(),
                rng.range(0.15, 0.75),
                rng.range(0.3, 0.9),
            ));
        }
    }
    out
}

/// Voronoi cells: seed points with a palette index.
struct Voronoi {
    seeds: Vec<(Vec3, usize)>,
}

impl Voronoi {
    fn new(rng: &mut SplitMix64, n: usize, lo: Vec3, hi: Vec3, colours: usize) -> Self {
        let seeds = (0..n)
            .map(|i| {
                let p = Vec3::new(
                    rng.range(lo.x, hi.x),
                    rng.range(lo.y, hi.y),
                    rng.range(lo.z, hi.z),
                );
                (p, i % colours.max(1))
            })
            .collect();
        Self { seeds }
    }

    fn cell(&self, p: Vec3) -> usize {
        let mut best = (f32::INFINITY, 0);
        for &(s, c) in &self.seeds {
            let d = s.distance_squared(p);
            if d < best.0 {
                best = (d, c);
            }
        }
        best.1
    }
}

/// Object-local signed distance functions (q: x right, y up from the floor,
/// z toward the viewer along the floor).
#[derive(Clone, Debug)]
enum Shape {
    Sphere {
        r: f32,
    },
    Box {
        half: f32,
        round: f32,
        yaw: f32,
    },
    Cylinder {
        r: f32,
        half_h: f32,
    },
    Torus {
        centre_y: f32,
        major: f32,
        minor: f32,
    },
    Blob {
        balls: Vec<(Vec3, f32)>,
        k: f32,
    },
}

fn smin(a: f32, b: f32, k: f32) -> f32 {
    let h = (0.5 + 0.5 * (b - a) / k).clamp(0.0, 1.0);
    b + (a - b) * h - k * h * (1.0 - h)
}

impl Shape {
    fn sdf(&self, q: Vec3) -> f32 {
        match self {
            Shape::Sphere { r } => (q - Vec3::new(0.0, *r, 0.0)).length() - r,
            Shape::Box { half, round, yaw } => {
                let p = q - Vec3::new(0.0, *half, 0.0);
                let (s, c) = yaw.sin_cos();
                let p = Vec3::new(c * p.x - s * p.z, p.y, s * p.x + c * p.z);
                let d = p.abs() - Vec3::splat(half - round);
                d.max(Vec3::ZERO).length() + d.max_element().min(0.0) - round
            }
            Shape::Cylinder { r, half_h } => {
                let p = q - Vec3::new(0.0, *half_h, 0.0);
                let dx = (p.x * p.x + p.z * p.z).sqrt() - r;
                let dy = p.y.abs() - half_h;
                dx.max(dy).min(0.0) + (dx.max(0.0).powi(2) + dy.max(0.0).powi(2)).sqrt()
            }
            Shape::Torus {
                centre_y,
                major,
                minor,
            } => {
                let p = q - Vec3::new(0.0, *centre_y, 0.0);
                let ring = (p.x * p.x + p.y * p.y).sqrt() - major;
                (ring * ring + p.z * p.z).sqrt() - minor
            }
            Shape::Blob { balls, k } => {
                let mut d = f32::INFINITY;
                for &(c, r) in balls {
                    let di = (q - c).length() - r;
                    d = if d.is_finite() { smin(d, di, *k) } else { di };
                }
                d
            }
        }
    }
}

/// The camera-space frame of the object standing on the floor.
struct Placement {
    foot: Vec3,
    right: Vec3,
    up: Vec3,
    fwd: Vec3,
}

impl Placement {
    fn local(&self, p: Vec3) -> Vec3 {
        let d = p - self.foot;
        Vec3::new(d.dot(self.right), d.dot(self.up), d.dot(self.fwd))
    }
}

struct World {
    shape: Shape,
    place: Placement,
    /// Bounding ball (camera space) of the object.
    ball: (Vec3, f32),
    /// Camera-space y of the wall/floor junction.
    horizon_y: f32,
    pitch: f32,
    scale: f32,
}

impl World {
    fn sdf(&self, p: Vec3) -> f32 {
        self.shape.sdf(self.place.local(p))
    }

    fn background_z(&self, y: f32) -> f32 {
        if y >= self.horizon_y {
            0.0
        } else {
            (self.horizon_y - y) / self.pitch.tan()
        }
    }

    /// Sphere-traces the orthographic ray at camera `(x, y)`; the hit point if
    /// it lies in front of the background.
    fn trace(&self, x: f32, y: f32) -> Option<Vec3> {
        let (c, r) = self.ball;
        let d2 = (x - c.x).powi(2) + (y - c.y).powi(2);
        if d2 >= r * r {
            return None;
        }
        let half = (r * r - d2).sqrt();
        let (z0, z1) = (c.z + half, c.z - half);
        let eps = 1e-3 * self.scale;
        let mut z = z0;
        for _ in 0..160 {
            let p = Vec3::new(x, y, z);
            let d = self.sdf(p);
            if d < eps {
                return (z > self.background_z(y)).then_some(p);
            }
            z -= d;
            if z < z1 {
                return None;
            }
        }
        None
    }

    fn normal_at(&self, p: Vec3) -> Vec3 {
        let e = 1e-3 * self.scale;
        let g = Vec3::new(
            self.sdf(p + Vec3::X * e) - self.sdf(p - Vec3::X * e),
            self.sdf(p + Vec3::Y * e) - self.sdf(p - Vec3::Y * e),
            self.sdf(p + Vec3::Z * e) - self.sdf(p - Vec3::Z * e),
        );
        g.normalize_or(Vec3::Z)
    }
}

/// Renders a scene of `kind` at `width x height` lit by `light` (direction
/// times strength, camera space) and `ambient`; `seed` picks the camera pitch,
/// horizon, object size and place, and the albedo patterns. Deterministic.
#[must_use]
pub fn scene(
    kind: SceneKind,
    width: usize,
    height: usize,
    light: Vec3,
    ambient: f32,
    seed: u64,
) -> Scene {
    let mut rng = SplitMix64::new(seed ^ 0x05EE_D0F5_CE7E);
    let (wf, hf) = (width.max(1) as f32, height.max(1) as f32);
    let pitch = rng.range(20.0, 45.0).to_radians();
    let horizon_y = hf * (0.5 - rng.range(0.4, 0.6));
    let r = 0.2 * wf.min(hf) * rng.range(0.9, 1.15);
    let up = Vec3::new(0.0, pitch.cos(), pitch.sin());
    let right = Vec3::X;
    let fwd = right.cross(up);
    // Foot point on the floor, far enough in front of the wall.
    let mut foot_y = horizon_y - rng.range(0.3, 0.5) * (horizon_y + hf / 2.0);
    foot_y = foot_y.min(horizon_y - 1.4 * r * pitch.tan());
    foot_y = foot_y.max(-hf / 2.0 + 0.12 * hf + r * pitch.sin());
    let foot_x = rng.range(-0.15, 0.15) * wf;
    let foot = Vec3::new(foot_x, foot_y, (horizon_y - foot_y) / pitch.tan());
    let shape = match kind {
        SceneKind::Sphere => Shape::Sphere { r },
        SceneKind::Box => Shape::Box {
            half: 0.75 * r,
            round: 0.04 * r,
            yaw: rng.range(0.35, 1.2),
        },
        SceneKind::Cylinder => Shape::Cylinder {
            r: 0.65 * r,
            half_h: 0.85 * r,
        },
        SceneKind::Torus => Shape::Torus {
            centre_y: r,
            major: 0.68 * r,
            minor: 0.32 * r,
        },
        SceneKind::Blob => Shape::Blob {
            balls: (0..4)
                .map(|_| {
                    let rad = rng.range(0.35, 0.6) * r;
                    let c = Vec3::new(
                        rng.range(-0.5, 0.5) * r,
                        rng.range(rad, 1.6 * r - rad * 0.5),
                        rng.range(-0.4, 0.4) * r,
                    );
                    (c, rad)
                })
                .collect(),
            k: 0.3 * r,
        },
    };
    let place = Placement {
        foot,
        right,
        up,
        fwd,
    };
    let world = World {
        shape,
        ball: (foot + up * r, 2.2 * r),
        place,
        horizon_y,
        pitch,
        scale: r,
    };

    // Albedo patterns.
    let colours = palette(&mut rng, 10);
    let wall_cells = Voronoi::new(
        &mut rng,
        12,
        Vec3::new(-wf / 2.0, horizon_y, 0.0),
        Vec3::new(wf / 2.0, hf / 2.0, 0.0),
        4,
    );
    let floor_checker = rng.next_f32() < 0.5;
    let floor_depth = (horizon_y + hf / 2.0) / pitch.sin();
    let floor_cells = Voronoi::new(
        &mut rng,
        8,
        Vec3::new(-wf / 2.0, 0.0, 0.0),
        Vec3::new(wf / 2.0, floor_depth, 0.0),
        3,
    );
    let tile = rng.range(0.12, 0.22) * wf;
    let obj_cells = Voronoi::new(
        &mut rng,
        6,
        Vec3::new(-1.2 * r, 0.0, -1.2 * r),
        Vec3::new(1.2 * r, 2.0 * r, 1.2 * r),
        3,
    );
    let (ph1, ph2) = (
        rng.range(0.0, std::f32::consts::TAU),
        rng.range(0.0, std::f32::consts::TAU),
    );
    let (lam1, lam2) = (rng.range(0.5, 0.9) * wf, rng.range(0.5, 0.9) * hf);
    let wall_base = 0;
    let floor_base = 4;
    let obj_base = 7;

    let floor_normal = up;
    let pix_to_cam = |px: f32, py: f32| (px - wf / 2.0, hf / 2.0 - py);

    let n = width * height;
    // One pixel: whether the ray hit the object, its normal, albedo and shading.
    let pixel = |px: usize, py: usize| -> (bool, Vec3, [f32; 3], f32) {
        let (x, y) = pix_to_cam(px as f32 + 0.5, py as f32 + 0.5);
        let (hit, normal, base) = if let Some(p) = world.trace(x, y) {
            let q = world.place.local(p);
            (
                true,
                world.normal_at(p),
                colours[obj_base + obj_cells.cell(q)],
            )
        } else if y >= horizon_y {
            let c = wall_cells.cell(Vec3::new(x, y, 0.0));
            (false, Vec3::Z, colours[wall_base + c])
        } else {
            let t = (horizon_y - y) / pitch.sin();
            let c = if floor_checker {
                let (i, j) = ((x / tile).floor() as i64, (t / tile).floor() as i64);
                ((i + j).rem_euclid(2)) as usize
            } else {
                floor_cells.cell(Vec3::new(x, t, 0.0))
            };
            (false, floor_normal, colours[floor_base + c])
        };
        let vary = 1.0
            + 0.06
                * (std::f32::consts::TAU * x / lam1 + ph1).sin()
                * (std::f32::consts::TAU * y / lam2 + ph2).cos();
        let a = base.map(|v| (v * vary).clamp(0.02, 0.95));
        let s = normal.dot(light).max(0.0) + ambient;
        (hit, normal, a, s)
    };
    // Rows in parallel (the editor's demo object is rendered on its opening path).
    let pixel = &pixel;
    let pixels: Vec<(bool, Vec3, [f32; 3], f32)> = (0..height)
        .into_par_iter()
        .flat_map_iter(|py| (0..width).map(move |px| pixel(px, py)))
        .collect();
    let mut image = Vec::with_capacity(n);
    let mut albedo = Vec::with_capacity(n);
    let mut shading = Vec::with_capacity(n);
    let mut normals = Vec::with_capacity(n);
    let mut hit = Vec::with_capacity(n);
    for (h, normal, a, s) in pixels {
        hit.push(h);
        albedo.push(a);
        shading.push(s);
        normals.push(normal);
        image.push([a[0] * s, a[1] * s, a[2] * s]);
    }

    // Antialiased mask: 4x4 supersampling on silhouette pixels only.
    let mut mask: Vec<f32> = hit.iter().map(|&h| if h { 1.0 } else { 0.0 }).collect();
    for py in 0..height {
        for px in 0..width {
            let i = py * width + px;
            let border = [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)]
                .iter()
                .any(|&(dx, dy)| {
                    let (qx, qy) = (px as i64 + dx, py as i64 + dy);
                    qx >= 0
                        && qy >= 0
                        && (qx as usize) < width
                        && (qy as usize) < height
                        && hit[qy as usize * width + qx as usize] != hit[i]
                });
            if border {
                let mut count = 0;
                for sy in 0..4 {
                    for sx in 0..4 {
                        let (x, y) = pix_to_cam(
                            px as f32 + (sx as f32 + 0.5) / 4.0,
                            py as f32 + (sy as f32 + 0.5) / 4.0,
                        );
                        count += usize::from(world.trace(x, y).is_some());
                    }
                }
                mask[i] = count as f32 / 16.0;
            }
        }
    }

    Scene {
        kind,
        image: Image {
            width,
            height,
            data: image,
        },
        albedo: Image {
            width,
            height,
            data: albedo,
        },
        shading: Image {
            width,
            height,
            data: shading,
        },
        normals: Image {
            width,
            height,
            data: normals,
        },
        mask: Image {
            width,
            height,
            data: mask,
        },
        light,
        ambient,
    }
}

/// Eight 256x192 scenes covering every [`SceneKind`] under varied lights:
/// frontal, from above, from below, grazing from either side, strengths 0.8
/// to 1.3 (some pixels above 1) and ambient 0.05 to 0.5.
#[must_use]
pub fn standard_set() -> Vec<Scene> {
    standard_set_at(256, 192)
}

/// The scenes of [`standard_set`] rendered at `width x height` (the same
/// geometry, lights and patterns, scaled), for resolution studies and benchmarks.
#[must_use]
pub fn standard_set_at(width: usize, height: usize) -> Vec<Scene> {
    let lights: [(SceneKind, [f32; 3], f32, f32); 8] = [
        (SceneKind::Sphere, [0.5, 0.5, 0.7], 1.0, 0.2),
        (SceneKind::Box, [-0.6, 0.4, 0.7], 1.0, 0.1),
        (SceneKind::Cylinder, [0.9, 0.15, 0.25], 1.2, 0.05),
        (SceneKind::Torus, [0.0, 0.9, 0.4], 0.9, 0.3),
        (SceneKind::Blob, [-0.3, -0.2, 0.93], 1.0, 0.5),
        (SceneKind::Sphere, [-0.95, 0.2, 0.2], 1.1, 0.08),
        (SceneKind::Box, [0.2, 0.7, 0.7], 1.3, 0.15),
        (SceneKind::Blob, [0.7, -0.1, 0.7], 0.8, 0.4),
    ];
    lights
        .iter()
        .enumerate()
        .map(|(i, &(kind, dir, strength, ambient))| {
            let l = Vec3::from(dir).normalize() * strength;
            scene(kind, width, height, l, ambient, 1000 + i as u64)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scenes_are_consistent_and_deterministic() {
        for kind in SceneKind::ALL {
            let l = Vec3::new(0.4, 0.6, 0.7);
            let s = scene(kind, 96, 72, l, 0.2, 7);
            let t = scene(kind, 96, 72, l, 0.2, 7);
            assert_eq!(s.image, t.image);
            let inside = s.mask.data.iter().filter(|&&m| m > 0.5).count();
            assert!(inside > 200, "{kind:?}: object covers {inside} px");
            assert!(inside < s.mask.len() / 2, "{kind:?}");
            for i in 0..s.image.len() {
                let (a, sh, n) = (s.albedo.data[i], s.shading.data[i], s.normals.data[i]);
                assert!((n.length() - 1.0).abs() < 1e-3);
                assert!(a.iter().all(|&v| (0.02..=0.95).contains(&v)));
                assert!((sh - (n.dot(l).max(0.0) + 0.2)).abs() < 1e-5);
                for (v, a) in s.image.data[i].iter().zip(a) {
                    assert_eq!(*v, a * sh);
                }
                assert!((0.0..=1.0).contains(&s.mask.data[i]));
            }
        }
    }

    #[test]
    fn background_has_wall_and_floor_and_sphere_normals_face_out() {
        let s = scene(SceneKind::Sphere, 128, 96, Vec3::Z, 0.1, 3);
        // Top-left pixel is wall, bottom-left is floor.
        assert_eq!(s.normals.get(0, 0), Vec3::Z);
        let floor = s.normals.get(0, 95);
        assert!(floor.y > 0.6 && floor.z > 0.3, "{floor}");
        // The rightmost object pixel of the middle object row points right.
        let rows: Vec<usize> = (0..96)
            .filter(|&y| (0..128).any(|x| s.mask.get(x, y) > 0.5))
            .collect();
        let mid = rows[rows.len() / 2];
        let xs: Vec<usize> = (0..128).filter(|&x| s.mask.get(x, mid) > 0.5).collect();
        assert!(s.normals.get(xs[xs.len() - 1], mid).x > 0.5);
        assert!(s.normals.get(xs[0], mid).x < -0.5);
        // Top object pixel points up.
        let top = rows[0];
        let x = (0..128).find(|&x| s.mask.get(x, top) > 0.5).unwrap_or(0);
        assert!(s.normals.get(x, top).y > 0.3);
    }

    #[test]
    fn tiny_and_empty_sizes_do_not_panic() {
        for (w, h) in [(0, 0), (1, 1), (3, 1), (1, 5)] {
            let s = scene(SceneKind::Torus, w, h, Vec3::Z, 0.1, 1);
            assert_eq!(s.image.len(), w * h);
        }
    }

    #[test]
    fn standard_set_varies() {
        let set = standard_set();
        assert!(set.len() >= 6);
        assert!(set
            .iter()
            .any(|s| s.image.data.iter().any(|p| p[0] > 1.0 || p[1] > 1.0)));
    }
}
