//! The inserted object's cast shadow and contact shadow on the background
//! (DESIGN §2 "shadow", §4), from the light model itself.
//!
//! Geometry is an image-space *pixel height* model (as in Sheng et al.,
//! "Controllable Shadow Generation Using Pixel Height Maps", ECCV 2022),
//! built from what the pipeline already has:
//!
//! * **Ground**: the floor normal `n_g` is the mean scene normal under the
//!   object ([`Ground::find`]); where the scene's normals say nothing (no
//!   upward-facing pixel anywhere) a floor seen from 30 degrees above is
//!   assumed ([`GroundSource::Assumed`]). Per column, the floor ends where
//!   the scene normals stop facing up above the contact row (a wall, a box,
//!   a shelf): those pixels are receivers standing on the floor at that row,
//!   at a height of their distance above it.
//! * **Object**: a card standing on the contact line (its lowest silhouette
//!   row), every pixel lifted by its height above that line, extruded away
//!   from the camera by [`THICKNESS`] of its width (a card alone casts a
//!   line under a side light).
//! * **Shadow**: a receiver is shadowed when the ray from it toward the light
//!   meets the object. With the floor plane and orthographic projection a ray
//!   is a straight line in the image, so one pass over the object's mask
//!   ([`Caster`]'s ray-max map) answers every receiver in O(1). The penumbra
//!   grows with the distance from the contact ([`PENUMBRA`] x softness); a
//!   contact shadow (ambient occlusion) darkens the floor along the
//!   silhouette's base.
//!
//! Where it acts: only the background's **shading**. A pixel of occlusion `o`
//! keeps the ambient term (less [`AO_AMBIENT`] of the contact shadow) and
//! loses `o` of the directional term: `c_col * c * v_a + l_col * v * s *
//! max(n . l, 0)` with `v = 1 - o`. The image is multiplied by that over the
//! unshadowed shading, so the background's albedo is untouched; pixels with
//! zero occlusion are not touched at all (the outside-mask-or-shadow
//! invariant, DESIGN §4).

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use crate::buffer::{bounding_box, Normals, Plane, Rect, Rgb};
use crate::light::Light;

/// The object's extent away from the camera, as a fraction of its width.
/// Chosen on the "select" held-out renders (`training/shadow_eval.py`): 0.1,
/// 0.25, 0.35, 0.5 and 1.0 gave a band RMSE of 0.0776, 0.0741, 0.0720
/// (opacity 0.7), 0.0759 and 0.0852 (a silhouette extruded too deep fills
/// the space between a table's legs).
pub const THICKNESS: f32 = 0.35;
/// Penumbra radius per pixel of distance between occluder and receiver, at
/// softness 1. On the "select" renders the band RMSE falls steadily with more
/// blur (0.0720, 0.0718, 0.0714, 0.0710, 0.0705 for 0.03, 0.06, 0.12, 0.18,
/// 0.24: a soft shadow in the wrong place costs less than a crisp one), so
/// this is a judgement, not the optimum: soft enough for indoor light, still
/// a visible edge under a sun; Softness changes it.
pub const PENUMBRA: f32 = 0.12;
/// Reach of the contact shadow below the base, as a fraction of the object's height, at softness 1.
pub const AO_REACH: f32 = 0.05;
/// Darkness of the contact shadow at the contact line.
pub const AO_STRENGTH: f32 = 0.7;
/// Share of the contact shadow that also takes away ambient light.
pub const AO_AMBIENT: f32 = 0.5;
/// A scene normal is floor when its angle to the floor normal is below 25 degrees.
const FLOOR_COS: f32 = 0.906;
/// Pitch of the assumed floor (the classical layout prior's).
pub const ASSUMED_PITCH_DEG: f32 = 30.0;
/// Long side of the caster's mask grid (the object's crop is resampled to it).
pub const CASTER_SIZE: usize = 256;
/// Lowest elevation (sine) the penumbra's growth assumes (about 9 degrees).
const MIN_PENUMBRA_SIN: f32 = 0.15;
/// Lowest light elevation above the floor (sine): lower lights cast 20x-height shadows.
const MIN_ELEVATION_SIN: f32 = 0.05;
/// Occlusion below this is none (so the untouched region is exact).
const MIN_OCCLUSION: f32 = 1.0 / 1024.0;
/// Upsampled occlusion below this counts as none: one 16-bit code, so a
/// pixel is darkened exactly where the written `shadow.png` is not 0.
pub const MATTE_EPS: f32 = 1.0 / 65535.0;

/// The artist's shadow controls.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShadowSettings {
    /// Cast a shadow (where a ground is found).
    pub enabled: bool,
    /// How much of the directional light a fully shadowed pixel loses (0..1).
    pub opacity: f32,
    /// Penumbra and contact-shadow size multiplier (0 hard .. 4 very soft).
    pub softness: f32,
}

impl Default for ShadowSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            // 0.6-0.8 were within 0.1% band RMSE of each other on the select renders.
            opacity: 0.7,
            softness: 1.0,
        }
    }
}

impl ShadowSettings {
    /// Opacity and softness clamped to their ranges (NaN becomes the default).
    #[must_use]
    pub fn clamped(self) -> Self {
        let d = Self::default();
        let fix =
            |v: f32, lo: f32, hi: f32, def: f32| if v.is_nan() { def } else { v.clamp(lo, hi) };
        Self {
            enabled: self.enabled,
            opacity: fix(self.opacity, 0.0, 1.0, d.opacity),
            softness: fix(self.softness, 0.0, 4.0, d.softness),
        }
    }
}

/// Where the floor normal came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GroundSource {
    /// The scene's normals under the object face up.
    Scene,
    /// The scene's normals say nothing about a floor: a plane through the contact line is assumed.
    Assumed,
}

/// Why no ground was found under an object.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("no floor under the object (the scene's normals there do not face up)")]
pub struct NoGround;

/// Why an object casts no shadow (each front end says what the user can do).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum NoShadow {
    #[error("the object mask selects nothing")]
    EmptyMask,
    #[error(transparent)]
    NoGround(#[from] NoGround),
}

/// The receiving geometry: floor normal, where the floor ends per column, and
/// the scene's normals for each receiver's own light term. Coordinates are
/// the composite's pixels.
#[derive(Clone, Debug)]
pub struct Ground {
    pub normal: Vec3,
    pub source: GroundSource,
    /// Scene normals (receivers) and their grid's pixels per composite pixel.
    normals: Option<Normals>,
    scale: Vec2,
    /// Per normals column, the composite row where the floor ends above the contact
    /// (receivers above it stand on it); `-inf` where the floor goes on.
    wall_base: Vec<f32>,
}

fn assumed_normal() -> Vec3 {
    let p = ASSUMED_PITCH_DEG.to_radians();
    Vec3::new(0.0, p.cos(), p.sin())
}

impl Ground {
    /// A horizontal plane through the contact line, seen from
    /// [`ASSUMED_PITCH_DEG`] above, with no walls.
    #[must_use]
    pub fn assumed() -> Self {
        Self {
            normal: assumed_normal(),
            source: GroundSource::Assumed,
            normals: None,
            scale: Vec2::ONE,
            wall_base: Vec::new(),
        }
    }

    /// The floor under `caster` from the scene's `normals`, which cover the
    /// composite of `size` pixels (any resolution; a background that is not
    /// aligned is read at the same relative position). [`Ground::assumed`] when
    /// no scene pixel faces up; [`NoGround`] when some do but not under the object.
    pub fn find(
        normals: &Normals,
        size: (usize, usize),
        caster: &Caster,
    ) -> Result<Self, NoGround> {
        let (nw, nh) = (normals.width, normals.height);
        if nw == 0 || nh == 0 || size.0 == 0 || size.1 == 0 {
            return Ok(Self::assumed());
        }
        let scale = Vec2::new(nw as f32 / size.0 as f32, nh as f32 / size.1 as f32);
        let up = |n: Vec3| n.y > 0.5;
        let upward = normals.data.iter().filter(|n| up(**n)).count();
        if upward * 50 < normals.data.len() {
            return Ok(Self::assumed());
        }
        // Under the object: its columns, from a quarter of its height above the contact to a little below.
        let x0 = ((caster.left * scale.x) as usize).min(nw - 1);
        let x1 = ((caster.right * scale.x).ceil() as usize).clamp(x0 + 1, nw);
        let h = caster.height();
        let y0 = (((caster.contact - 0.25 * h) * scale.y).max(0.0) as usize).min(nh - 1);
        let y1 = (((caster.contact + 0.05 * h) * scale.y).ceil() as usize + 2).clamp(y0 + 1, nh);
        let (mut sum, mut count, mut total) = (Vec3::ZERO, 0usize, 0usize);
        for y in y0..y1 {
            for x in x0..x1 {
                let n = normals.get(x, y);
                total += 1;
                if up(n) && n.is_finite() {
                    sum += n;
                    count += 1;
                }
            }
        }
        if count * 4 < total || count == 0 {
            return Err(NoGround);
        }
        let normal = sum.normalize_or(assumed_normal());
        // Per column: scan up from the contact for two rows that are not floor.
        let start = ((caster.contact * scale.y) as usize).min(nh - 1);
        let wall_base = (0..nw)
            .map(|x| {
                let floor = |y: usize| normals.get(x, y).dot(normal) >= FLOOR_COS;
                let mut y = start;
                while y >= 1 {
                    if !floor(y) && !floor(y - 1) {
                        return (y + 1) as f32 / scale.y;
                    }
                    y -= 1;
                }
                f32::NEG_INFINITY
            })
            .collect();
        Ok(Self {
            normal,
            source: GroundSource::Scene,
            normals: Some(normals.clone()),
            scale,
            wall_base,
        })
    }

    /// The receiver at composite pixel `(u, v)`: the row of its foot on the
    /// floor, its height above it, and its normal.
    #[inline]
    fn receiver(&self, u: f32, v: f32) -> (f32, f32, Vec3) {
        let Some(n) = &self.normals else {
            return (v, 0.0, self.normal);
        };
        let x = ((u * self.scale.x) as usize).min(n.width - 1);
        let y = ((v * self.scale.y).max(0.0) as usize).min(n.height - 1);
        let normal = n.get(x, y);
        let base = self.wall_base.get(x).copied().unwrap_or(f32::NEG_INFINITY);
        if v < base {
            (base, base - v, normal)
        } else {
            (v, 0.0, normal)
        }
    }

    /// Whether any column between composite columns `u0..u1` has a wall above the contact.
    fn has_wall(&self, u0: f32, u1: f32) -> Option<f32> {
        let x0 = (u0.max(0.0) * self.scale.x) as usize;
        let x1 = ((u1.max(0.0) * self.scale.x).ceil() as usize).min(self.wall_base.len());
        self.wall_base
            .get(x0..x1.max(x0))?
            .iter()
            .copied()
            .filter(|b| b.is_finite())
            .reduce(f32::min)
    }
}

/// Image displacement of a shadow per pixel of height above the floor, for
/// the unit light direction `l` and floor normal `n_g` (orthographic view:
/// image x is camera x, image rows go down camera y).
#[must_use]
pub fn shadow_step(l: Vec3, n_g: Vec3) -> Vec2 {
    let l = l.normalize_or(Vec3::Z);
    let a = l.dot(n_g);
    let l = if a < MIN_ELEVATION_SIN {
        (l + (MIN_ELEVATION_SIN - a) * n_g).normalize_or(n_g)
    } else {
        l
    };
    let d = n_g - l / l.dot(n_g).max(MIN_ELEVATION_SIN * 0.5);
    Vec2::new(d.x, -d.y) / image_height_per_unit(n_g)
}

/// Image pixels per unit of height above the floor.
fn image_height_per_unit(n_g: Vec3) -> f32 {
    Vec2::new(n_g.x, n_g.y).length().max(0.2)
}

/// Floor tangents: `t1` along image x, `t2` toward the viewer.
fn floor_tangents(n_g: Vec3) -> (Vec3, Vec3) {
    let t1 = (Vec3::X - n_g * n_g.x).normalize_or(Vec3::X);
    let t2 = n_g.cross(t1);
    (t1, if t2.z < 0.0 { -t2 } else { t2 })
}

/// Image rows per unit of floor distance away from the camera.
fn depth_rows_per_unit(n_g: Vec3) -> f32 {
    floor_tangents(n_g).1.y.abs()
}

/// The unit light direction whose shadow of a point `height` pixels above
/// the floor falls `offset` pixels from its foot (image x right, rows down):
/// azimuth from the direction, elevation from the length. `None` for a
/// degenerate floor (seen edge-on) or a zero height.
#[must_use]
pub fn light_from_shadow(n_g: Vec3, offset: Vec2, height: f32) -> Option<Vec3> {
    if height.is_nan() || height <= 0.5 || !offset.is_finite() {
        return None;
    }
    let (t1, t2) = floor_tangents(n_g);
    let w = -offset / height * image_height_per_unit(n_g);
    let (p1, p2) = (Vec2::new(t1.x, -t1.y), Vec2::new(t2.x, -t2.y));
    let det = p1.x * p2.y - p2.x * p1.y;
    if det.abs() < 1e-3 {
        return None;
    }
    let x = (w.x * p2.y - p2.x * w.y) / det;
    let y = (p1.x * w.y - w.x * p1.y) / det;
    let cot = x.hypot(y);
    if cot < 1e-6 {
        return Some(n_g);
    }
    let e = (1.0 / cot).atan();
    let t = (t1 * x + t2 * y) / cot;
    Some((n_g * e.sin() + t * e.cos()).normalize_or(n_g))
}

/// The object as a shadow caster: its mask on a grid over `rect` of the
/// composite, and where it touches the floor.
#[derive(Clone, Debug)]
pub struct Caster {
    /// Composite region the mask grid covers.
    rect: Rect,
    /// Mask pixels per composite pixel.
    scale: f32,
    mask: Plane,
    /// Contact row (the lowest silhouette row), composite pixels.
    pub contact: f32,
    /// Topmost silhouette row, composite pixels.
    pub top: f32,
    /// Silhouette columns, composite pixels.
    pub left: f32,
    pub right: f32,
    /// Centre of the columns that touch the contact line (composite column).
    pub foot_x: f32,
    /// Per mask column, how much of it touches the floor (blurred 0..1).
    footprint: Vec<f32>,
}

impl Caster {
    /// A caster from the object's soft `mask` (working resolution) covering
    /// `rect` of the composite. `None` when the mask selects nothing.
    #[must_use]
    pub fn new(mask: &Plane, rect: Rect) -> Option<Self> {
        if mask.width == 0 || mask.height == 0 || rect.width == 0 || rect.height == 0 {
            return None;
        }
        // The shadow is soft: its caster needs no more than CASTER_SIZE pixels
        // (the ray-max passes are then ~1 ms whatever the object's size).
        let (w, h) = crate::resample::fit_within(mask.width, mask.height, CASTER_SIZE);
        let small;
        let mask = if (w, h) == (mask.width, mask.height) {
            mask
        } else {
            small = crate::resample::resize_plane(mask, w, h);
            &small
        };
        let bbox = bounding_box(mask, 0.5).or_else(|| bounding_box(mask, 0.0))?;
        let scale = w as f32 / rect.width as f32;
        let bottom_m = bbox.y + bbox.height; // one past the lowest row
        let tol = (0.03 * bbox.height as f32 + 1.0) as usize;
        let mut footprint: Vec<f32> = (0..w)
            .map(|x| {
                let lowest = (0..h).rev().find(|&y| mask.get(x, y) > 0.5);
                match lowest {
                    Some(y) if y + 1 + tol >= bottom_m => 1.0,
                    _ => 0.0,
                }
            })
            .collect();
        let (mut sx, mut n) = (0.0f32, 0.0f32);
        for (x, f) in footprint.iter().enumerate() {
            sx += *f * (x as f32 + 0.5);
            n += *f;
        }
        let foot_m = if n > 0.0 {
            sx / n
        } else {
            bbox.x as f32 + bbox.width as f32 / 2.0
        };
        let r = ((AO_REACH * bbox.height as f32) as usize).max(1);
        footprint = blur_1d(&footprint, r);
        let to_full_x = |m: f32| rect.x as f32 + m / scale;
        let to_full_y = |m: f32| rect.y as f32 + m / scale;
        Some(Self {
            rect,
            scale,
            mask: mask.map(|a| a.clamp(0.0, 1.0)),
            contact: to_full_y(bottom_m as f32),
            top: to_full_y(bbox.y as f32),
            left: to_full_x(bbox.x as f32),
            right: to_full_x((bbox.x + bbox.width) as f32),
            foot_x: to_full_x(foot_m),
            footprint,
        })
    }

    /// Silhouette height above the contact line, composite pixels.
    #[must_use]
    pub fn height(&self) -> f32 {
        (self.contact - self.top).max(1.0)
    }

    /// The foot point (centre of the contact), composite pixels.
    #[must_use]
    pub fn foot(&self) -> Vec2 {
        Vec2::new(self.foot_x, self.contact)
    }

    /// Per mask pixel `p`, the largest mask value on the ray from it toward
    /// the light over `window` pixels of height (`p + t (-step_x, -1)`,
    /// `0 <= t <= window`, one mask row per unit), then a box pyramid of it
    /// for the penumbra. Built by doubling (a sparse-table range maximum along
    /// the sheared columns): `log2(window)` passes over the mask.
    fn ray_max_pyramid(&self, step_x: f32, window: f32) -> Vec<Plane> {
        let h = self.mask.height;
        let window = if window.is_finite() {
            (window.max(0.0).round() as usize).min(h)
        } else {
            h
        };
        // `shifted(p, k)`: p's value k rows up and k * step_x columns across (0 outside).
        let shifted_max = |src: &Plane, k: usize| -> Plane {
            let w = src.width;
            let dx = k as f32 * step_x;
            let mut out = src.clone();
            out.data.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
                if y < k {
                    return;
                }
                let prev = &src.data[(y - k) * w..(y - k + 1) * w];
                for (x, o) in row.iter_mut().enumerate() {
                    let sx = x as f32 - dx;
                    let x0 = sx.floor();
                    let f = sx - x0;
                    let at = |i: f32| -> f32 {
                        if i < 0.0 || i >= w as f32 {
                            0.0
                        } else {
                            prev[i as usize]
                        }
                    };
                    *o = o.max(at(x0) * (1.0 - f) + at(x0 + 1.0) * f);
                }
            });
            out
        };
        // Range [0, k] for k = 1, 2, 4, ... up to the window, then the last
        // range as two overlapping ones.
        let mut r = self.mask.clone();
        if window > 0 {
            r = shifted_max(&r, 1);
            let mut k = 1;
            while 2 * k <= window {
                r = shifted_max(&r, k);
                k *= 2;
            }
            if window > k {
                r = shifted_max(&r, window - k);
            }
        }
        let mut levels = vec![r];
        while levels.len() < 8 {
            let last = &levels[levels.len() - 1];
            if last.width < 2 || last.height < 2 {
                break;
            }
            levels.push(downsample(last));
        }
        levels
    }
}

fn blur_1d(v: &[f32], r: usize) -> Vec<f32> {
    let n = v.len();
    let mut prefix = vec![0.0f32; n + 1];
    for i in 0..n {
        prefix[i + 1] = prefix[i] + v[i];
    }
    (0..n)
        .map(|i| {
            let a = i.saturating_sub(r);
            let b = (i + r + 1).min(n);
            (prefix[b] - prefix[a]) / (2 * r + 1) as f32
        })
        .collect()
}

fn downsample(p: &Plane) -> Plane {
    let (w, h) = (p.width.div_ceil(2), p.height.div_ceil(2));
    let mut out = Plane::filled(w, h, 0.0);
    for y in 0..h {
        for x in 0..w {
            let mut s = 0.0;
            for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                let (sx, sy) = (2 * x + dx, 2 * y + dy);
                if sx < p.width && sy < p.height {
                    s += p.get(sx, sy);
                }
            }
            out.set(x, y, s * 0.25);
        }
    }
    out
}

/// Bilinear sample of a pyramid level at level-0 pixel coordinates (0 outside).
fn sample_level(p: &Plane, x: f32, y: f32, level: usize) -> f32 {
    let k = (1u32 << level) as f32;
    let (x, y) = (x / k - 0.5, y / k - 0.5);
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let at = |i: f32, j: f32| -> f32 {
        if i < 0.0 || j < 0.0 || i >= p.width as f32 || j >= p.height as f32 {
            0.0
        } else {
            p.get(i as usize, j as usize)
        }
    };
    let a = at(x0, y0) * (1.0 - fx) + at(x0 + 1.0, y0) * fx;
    let b = at(x0, y0 + 1.0) * (1.0 - fx) + at(x0 + 1.0, y0 + 1.0) * fx;
    a * (1.0 - fy) + b * fy
}

/// Trilinear sample of the pyramid with a blur radius in level-0 pixels.
fn sample_pyramid(levels: &[Plane], x: f32, y: f32, radius: f32) -> f32 {
    if radius <= 1.0 {
        return sample_level(&levels[0], x, y, 0);
    }
    let l = radius.log2().clamp(0.0, (levels.len() - 1) as f32);
    let l0 = l.floor() as usize;
    let l1 = (l0 + 1).min(levels.len() - 1);
    let f = l - l0 as f32;
    let a = sample_level(&levels[l0], x, y, l0);
    if f <= 0.0 || l1 == l0 {
        return a;
    }
    a * (1.0 - f) + sample_level(&levels[l1], x, y, l1) * f
}

/// The object's box (padded by the penumbra), which a ray toward the light
/// must enter to be shadowed.
struct RayBox {
    left: f32,
    right: f32,
    top: f32,
    contact: f32,
}

impl RayBox {
    /// The first height `t` in `[t0, t1]` at which the ray from the receiver
    /// at column `u`, `h_r` above the floor, rising `sx` columns per row, is
    /// in the box.
    #[inline]
    fn enter(&self, u: f32, h_r: f32, sx: f32, t0: f32, t1: f32) -> Option<f32> {
        // Rows: contact - h_r - t within [top, contact].
        let (mut lo, mut hi) = (t0.max(-h_r), (self.contact - self.top - h_r).min(t1));
        if sx.abs() < 1e-6 {
            if u < self.left || u > self.right {
                return None;
            }
        } else {
            let (a, b) = ((u - self.right) / sx, (u - self.left) / sx);
            lo = lo.max(a.min(b));
            hi = hi.min(a.max(b));
        }
        (hi >= lo).then_some(lo)
    }
}

pub use crate::light::LightColors;

/// A computed shadow over a region of the composite.
#[derive(Clone, Debug)]
pub struct ShadowLayer {
    /// The composite region its grid covers.
    pub rect: Rect,
    /// The part of `rect` where it darkens anything (the bounding box of its
    /// non-zero cells, widened by the bilinear reach): nothing outside is touched.
    pub extent: Rect,
    /// Occlusion 0..1 (opacity applied) on a grid over `rect`.
    pub matte: Plane,
    /// `1 - shadowed / unshadowed shading` per channel on the same grid; 0 where `matte` is 0.
    pub darkening: Rgb,
}

/// One composite row of a [`ShadowLayer`], for sampling it pixel by pixel.
pub struct ShadowRow<'a> {
    /// The layer's `rect.x`.
    x0: usize,
    /// The layer's extent's columns `[start, end)`.
    extent: (usize, usize),
    w: usize,
    sx: f32,
    fy: f32,
    m: [&'a [f32]; 2],
    d: [&'a [[f32; 3]]; 2],
}

/// A composite column's two grid columns and horizontal weight in a
/// [`ShadowLayer`]: the same for every row, so a pass over many rows finds
/// them once ([`ShadowLayer::column`], [`ShadowRow::at_column`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShadowColumn {
    i0: usize,
    i1: usize,
    fx: f32,
}

impl ShadowRow<'_> {
    /// The darkening at column `x` (bilinear); `None` where the shadow does not reach.
    #[inline(always)]
    #[must_use]
    pub fn at(&self, x: usize) -> Option<[f32; 3]> {
        self.at_column(column(x, self.x0, self.extent, self.w, self.sx)?)
    }

    /// The darkening at a column found by [`ShadowLayer::column`] (bilinear);
    /// `None` where the shadow does not reach.
    #[inline(always)]
    #[must_use]
    pub fn at_column(&self, c: ShadowColumn) -> Option<[f32; 3]> {
        let ShadowColumn { i0, i1, fx } = c;
        let fy = self.fy;
        let [m0, m1] = self.m;
        let [d0, d1] = self.d;
        let taps = [
            (i0, m0, d0, (1.0 - fx) * (1.0 - fy)),
            (i1, m0, d0, fx * (1.0 - fy)),
            (i0, m1, d1, (1.0 - fx) * fy),
            (i1, m1, d1, fx * fy),
        ];
        let mut matte = 0.0f32;
        let mut out = [0.0f32; 3];
        for (i, m, d, wgt) in taps {
            if m[i] > 0.0 {
                matte += wgt * m[i];
                for c in 0..3 {
                    out[c] += wgt * d[i][c];
                }
            }
        }
        (matte >= MATTE_EPS).then_some(out)
    }
}

/// Composite column `x`'s [`ShadowColumn`] in a grid of `w` columns,
/// `sx` cells per pixel from column `x0`; `None` outside `extent`.
#[inline(always)]
fn column(x: usize, x0: usize, extent: (usize, usize), w: usize, sx: f32) -> Option<ShadowColumn> {
    if x < extent.0 || x >= extent.1 {
        return None;
    }
    let gx = ((x - x0) as f32 + 0.5) * sx - 0.5;
    // `gx > -0.5` (x >= x0): its floor without a libm call (`floorf` was a
    // tenth of a CPU drag frame).
    let i0f = if gx < 0.0 { -1.0 } else { (gx as u32) as f32 };
    Some(ShadowColumn {
        i0: (i0f.clamp(0.0, (w - 1) as f32)) as usize,
        i1: ((i0f + 1.0).clamp(0.0, (w - 1) as f32)) as usize,
        fx: gx - i0f,
    })
}

impl ShadowLayer {
    /// Grid cells per composite pixel (x, y).
    fn grid_scale(&self) -> (f32, f32) {
        (
            self.matte.width as f32 / self.rect.width.max(1) as f32,
            self.matte.height as f32 / self.rect.height.max(1) as f32,
        )
    }

    /// Composite column `x`'s grid columns, for [`ShadowRow::at_column`] in
    /// any row; `None` where the shadow's extent does not reach the column.
    #[must_use]
    pub fn column(&self, x: usize) -> Option<ShadowColumn> {
        let e = self.extent;
        column(
            x,
            self.rect.x,
            (e.x, e.x + e.width),
            self.matte.width,
            self.grid_scale().0,
        )
    }

    /// The darkening at composite pixel `(x, y)` (bilinear on the grid);
    /// `None` where the shadow does not reach.
    #[inline]
    #[must_use]
    pub fn darkening_at(&self, x: usize, y: usize) -> Option<[f32; 3]> {
        self.row(y)?.at(x)
    }

    /// Calls `f(x, darkening)` for each composite pixel of row `y` in
    /// `x0..x1` the shadow reaches: [`ShadowLayer::darkening_at`] with the
    /// bilinear weights computed once per row (the preview's path).
    pub fn for_each_in_row(
        &self,
        y: usize,
        x0: usize,
        x1: usize,
        mut f: impl FnMut(usize, [f32; 3]),
    ) {
        let Some(row) = self.row(y) else { return };
        let e = self.extent;
        for x in x0.max(e.x)..x1.min(e.x + e.width) {
            if let Some(d) = row.at(x) {
                f(x, d);
            }
        }
    }

    /// Row `y`'s sampler (its two grid rows and vertical weight), `None`
    /// where the shadow does not reach the row.
    #[inline]
    #[must_use]
    pub fn row(&self, y: usize) -> Option<ShadowRow<'_>> {
        let (r, e) = (self.rect, self.extent);
        if y < e.y || y >= e.y + e.height {
            return None;
        }
        let (w, h) = (self.matte.width, self.matte.height);
        let (sx, sy) = self.grid_scale();
        let gy = ((y - r.y) as f32 + 0.5) * sy - 0.5;
        let j0f = gy.floor();
        let fy = gy - j0f;
        let j0 = (j0f.clamp(0.0, (h - 1) as f32)) as usize;
        let j1 = ((j0f + 1.0).clamp(0.0, (h - 1) as f32)) as usize;
        Some(ShadowRow {
            x0: r.x,
            extent: (e.x, e.x + e.width),
            w,
            sx,
            fy,
            m: [
                &self.matte.data[j0 * w..(j0 + 1) * w],
                &self.matte.data[j1 * w..(j1 + 1) * w],
            ],
            d: [
                &self.darkening.data[j0 * w..(j0 + 1) * w],
                &self.darkening.data[j1 * w..(j1 + 1) * w],
            ],
        })
    }

    /// The occlusion at composite pixel `(x, y)` (bilinear; 0 outside).
    #[must_use]
    pub fn matte_at(&self, x: usize, y: usize) -> f32 {
        let (r, e) = (self.rect, self.extent);
        if x < e.x || y < e.y || x >= e.x + e.width || y >= e.y + e.height {
            return 0.0;
        }
        let (sx, sy) = self.grid_scale();
        let gx = ((x - r.x) as f32 + 0.5) * sx;
        let gy = ((y - r.y) as f32 + 0.5) * sy;
        let m = if (self.matte.width, self.matte.height) == (r.width, r.height) {
            self.matte.get(x - r.x, y - r.y)
        } else {
            crate::resample::sample_bilinear(&self.matte, gx - 0.5, gy - 0.5)
        };
        if m >= MATTE_EPS {
            m
        } else {
            0.0
        }
    }

    /// The matte over a whole composite of `full` pixels, on a `grid` of
    /// cells (each sampled at its centre).
    #[must_use]
    pub fn matte_over(&self, full: (usize, usize), grid: (usize, usize)) -> Plane {
        let (gw, gh) = grid;
        let (sx, sy) = (
            full.0 as f32 / gw.max(1) as f32,
            full.1 as f32 / gh.max(1) as f32,
        );
        let mut out = Plane::filled(gw, gh, 0.0);
        out.data
            .par_chunks_mut(gw.max(1))
            .enumerate()
            .for_each(|(y, row)| {
                let fy = (((y as f32 + 0.5) * sy) as usize).min(full.1.saturating_sub(1));
                for (x, v) in row.iter_mut().enumerate() {
                    let fx = (((x as f32 + 0.5) * sx) as usize).min(full.0.saturating_sub(1));
                    *v = self.matte_at(fx, fy);
                }
            });
        out
    }

    /// The matte over a whole `width` x `height` composite (0 outside the region).
    #[must_use]
    pub fn full_matte(&self, width: usize, height: usize) -> Plane {
        self.matte_over((width, height), (width, height))
    }
}

/// Casts the shadow of `caster` on `ground` under `light` (in the
/// composite's shading units; only the ratio of ambient to strength matters)
/// with `colors`, over a composite of `size` pixels. The grid has at most
/// `max_side` cells along the region's long side (the editor asks for its
/// display pixels, the CLI for a working resolution). `None` when the shadow
/// is off or darkens nothing.
#[must_use]
pub fn cast(
    caster: &Caster,
    ground: &Ground,
    light: &Light,
    colors: LightColors,
    settings: ShadowSettings,
    size: (usize, usize),
    max_side: usize,
) -> Option<ShadowLayer> {
    let settings = settings.clamped();
    if !settings.enabled || settings.opacity <= 0.0 || size.0 == 0 || size.1 == 0 {
        return None;
    }
    let n_g = ground.normal;
    let l = light.unit_direction();
    let strength = light.strength();
    let ambient = light.ambient;
    if !(strength.is_finite() && ambient.is_finite()) || strength + ambient <= 0.0 {
        return None;
    }
    let s = shadow_step(l, n_g);
    // Occluder-to-receiver distance per pixel of height: 1 / sin(elevation)
    // (a low light's shadow lands far away, and blurs as much more).
    let reach_per_height = 1.0 / l.dot(n_g).max(MIN_PENUMBRA_SIN);
    let h_obj = caster.height();
    let width = (caster.right - caster.left).max(1.0);
    let depth_rows = THICKNESS * width * depth_rows_per_unit(n_g);
    let soft = settings.softness;
    let ao_sigma = AO_REACH * h_obj * (0.5 + 0.5 * soft) + 1.0;

    // Region: the object, its floor shadow (tip at the full height, thickness
    // and penumbra), the contact shadow, and walls above it.
    let reach = soft * PENUMBRA * h_obj * reach_per_height * 2.0 + ao_sigma * 3.0 + 2.0;
    let tip = s * h_obj;
    let xs = [
        caster.left,
        caster.right,
        caster.left + tip.x,
        caster.right + tip.x,
    ];
    let ys = [
        caster.top,
        caster.contact,
        caster.contact - depth_rows,
        caster.contact + tip.y,
        caster.contact - depth_rows + tip.y,
    ];
    let mut x0 = xs.iter().copied().fold(f32::INFINITY, f32::min) - reach;
    let x1 = xs.iter().copied().fold(f32::NEG_INFINITY, f32::max) + reach;
    let mut y0 = ys.iter().copied().fold(f32::INFINITY, f32::min) - reach;
    let y1 = ys.iter().copied().fold(f32::NEG_INFINITY, f32::max) + reach;
    if let Some(base) = ground.has_wall(x0, x1) {
        y0 = y0.min(base - h_obj - reach);
    }
    x0 = x0.max(0.0);
    y0 = y0.max(0.0);
    let x1 = x1.min(size.0 as f32);
    let y1 = y1.min(size.1 as f32);
    if !(x1 > x0 && y1 > y0) {
        return None;
    }
    let rect = Rect {
        x: x0 as usize,
        y: y0 as usize,
        width: ((x1.ceil() as usize).min(size.0))
            .saturating_sub(x0 as usize)
            .max(1),
        height: ((y1.ceil() as usize).min(size.1))
            .saturating_sub(y0 as usize)
            .max(1),
    };
    let (gw, gh) = crate::resample::fit_within(rect.width, rect.height, max_side.max(1));
    let (gsx, gsy) = (
        rect.width as f32 / gw as f32,
        rect.height as f32 / gh as f32,
    );

    // Occluder heights that shade one receiver span `depth_rows / |s.y|`
    // (the object's thickness seen along the shadow); a side light (s.y ~ 0)
    // spans the whole object.
    let window = if s.y.abs() < 1e-4 {
        f32::INFINITY
    } else {
        depth_rows / s.y.abs()
    };
    let levels = caster.ray_max_pyramid(s.x, window * caster.scale);
    let ms = caster.scale;
    let (rx, ry) = (caster.rect.x as f32, caster.rect.y as f32);
    let contact = caster.contact;
    let pad = soft * PENUMBRA * 2.0 * h_obj * reach_per_height + 1.0;
    let bbox = RayBox {
        left: caster.left - pad,
        right: caster.right + pad,
        top: caster.top - pad,
        contact,
    };
    let colors_k: [(f32, f32); 3] = [0, 1, 2].map(|k| (colors.direct[k], colors.ambient[k]));

    let mut matte = Plane::filled(gw, gh, 0.0);
    let mut darkening = Rgb::filled(gw, gh, [0.0; 3]);
    matte
        .data
        .par_chunks_mut(gw)
        .zip(darkening.data.par_chunks_mut(gw))
        .enumerate()
        .for_each(|(j, (mrow, drow))| {
            let v = rect.y as f32 + (j as f32 + 0.5) * gsy;
            for i in 0..gw {
                let u = rect.x as f32 + (i as f32 + 0.5) * gsx;
                let (v_g, h_r, n_r) = ground.receiver(u, v);
                let dv = v_g - contact;
                // Heights t >= 0 of occluders whose shadow lands here, for a
                // card anywhere in the object's thickness.
                let range = if s.y.abs() < 1e-4 {
                    (-dv >= 0.0 && -dv <= depth_rows).then_some((0.0, f32::INFINITY))
                } else {
                    let (a, b) = ((dv) / s.y, (dv + depth_rows) / s.y);
                    let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
                    (hi >= 0.0).then_some((lo.max(0.0), hi))
                };
                let occ = range
                    .and_then(|(t0, t1)| bbox.enter(u, h_r, s.x, t0, t1 + pad))
                    .map_or(0.0, |t| {
                        let uo = u - t * s.x;
                        let vo = contact - h_r - t;
                        let radius = (soft * PENUMBRA * t * reach_per_height + 0.5) * ms;
                        sample_pyramid(&levels, (uo - rx) * ms, (vo - ry) * ms, radius)
                    });
                // Contact shadow on the floor along the base.
                let d_ao = (v - contact) / ao_sigma;
                let ao = if h_r <= 0.0 && d_ao.abs() < 3.0 {
                    let col = ((u - rx) * ms) as isize;
                    let fp = if col >= 0 {
                        caster.footprint.get(col as usize).copied().unwrap_or(0.0)
                    } else {
                        0.0
                    };
                    AO_STRENGTH * fp * (-d_ao * d_ao).exp()
                } else {
                    0.0
                };
                let o = settings.opacity * occ.max(ao).clamp(0.0, 1.0);
                if o < MIN_OCCLUSION {
                    continue;
                }
                let v_dir = 1.0 - o;
                let v_amb = 1.0 - settings.opacity * AO_AMBIENT * ao;
                let d = strength * n_r.dot(l).max(0.0);
                let dk = colors_k.map(|(cd, ca)| {
                    let full = ca * ambient + cd * d;
                    if full <= 1e-8 {
                        0.0
                    } else {
                        (1.0 - (ca * ambient * v_amb + cd * d * v_dir) / full).clamp(0.0, 1.0)
                    }
                });
                mrow[i] = o;
                drow[i] = dk;
            }
        });
    let cells = bounding_box(&matte, 0.0)?;
    // Cells cover [x0 * gsx, (x1 + 1) * gsx); the bilinear reach adds one cell each side.
    let px0 = ((cells.x as f32 - 1.0) * gsx).floor().max(0.0) as usize;
    let py0 = ((cells.y as f32 - 1.0) * gsy).floor().max(0.0) as usize;
    let px1 = (((cells.x + cells.width + 1) as f32 * gsx).ceil() as usize).min(rect.width);
    let py1 = (((cells.y + cells.height + 1) as f32 * gsy).ceil() as usize).min(rect.height);
    let extent = Rect {
        x: rect.x + px0,
        y: rect.y + py0,
        width: px1.saturating_sub(px0).max(1),
        height: py1.saturating_sub(py0).max(1),
    };
    Some(ShadowLayer {
        rect,
        extent,
        matte,
        darkening,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `size` mask that is 1 over `xs` x `ys`.
    fn rect_mask(
        size: (usize, usize),
        xs: std::ops::Range<usize>,
        ys: std::ops::Range<usize>,
    ) -> Plane {
        let mut mask = Plane::filled(size.0, size.1, 0.0);
        for y in ys {
            for x in xs.clone() {
                mask.set(x, y, 1.0);
            }
        }
        mask
    }

    /// A 40x60 box standing with its base on row 150 of a 300x200 image.
    fn box_caster() -> Caster {
        let rect = Rect {
            x: 100,
            y: 60,
            width: 100,
            height: 120,
        };
        let mask = rect_mask((100, 120), 30..70, 30..90);
        Caster::new(&mask, rect).unwrap()
    }

    fn light(dir: Vec3) -> Light {
        Light::new(dir, 1.0, 0.25)
    }

    /// The default shadow of `c` on a 300x200 composite, on a 1:1 grid.
    fn cast_default(c: &Caster, g: &Ground, l: &Light) -> ShadowLayer {
        cast(
            c,
            g,
            l,
            LightColors::default(),
            ShadowSettings::default(),
            (300, 200),
            1000,
        )
        .expect("a shadow")
    }

    #[test]
    fn caster_finds_its_base() {
        let c = box_caster();
        assert_eq!(c.contact, 150.0);
        assert_eq!(c.top, 90.0);
        assert!((c.foot_x - 150.0).abs() < 1.0);
        assert!(Caster::new(&Plane::filled(10, 10, 0.0), box_caster().rect).is_none());
    }

    #[test]
    fn step_and_inverse_round_trip() {
        let n = assumed_normal();
        for l in [
            Vec3::new(0.7, 0.6, 0.3),
            Vec3::new(-0.5, 0.8, 0.2),
            Vec3::new(0.0, 0.6, 0.8),
            Vec3::new(0.2, 0.9, -0.3),
        ] {
            let l = l.normalize();
            let s = shadow_step(l, n);
            let back = light_from_shadow(n, s * 40.0, 40.0).unwrap();
            assert!((back - l).length() < 1e-3, "{l} -> {s} -> {back}");
        }
        // A light from the right casts the shadow to the left; a light toward the viewer, behind (up).
        assert!(shadow_step(Vec3::new(1.0, 1.0, 0.0), n).x < 0.0);
        assert!(shadow_step(Vec3::new(0.0, 0.5, 1.0), n).y < 0.0);
        assert!(light_from_shadow(n, Vec2::new(5.0, 0.0), 0.0).is_none());
    }

    #[test]
    fn side_light_shadows_the_far_side_only() {
        let c = box_caster();
        let g = Ground::assumed();
        let l = light(Vec3::new(-0.8, 0.6, 0.1));
        let s = cast_default(&c, &g, &l);
        let full = s.full_matte(300, 200);
        // Light from the left: the floor to the right of the box, just behind the contact, is dark.
        assert!(full.get(200, 146) > 0.5, "{}", full.get(200, 146));
        assert_eq!(full.get(90, 146), 0.0);
        // The top of the frame is untouched.
        assert_eq!(full.get(150, 5), 0.0);
        assert!(s.darkening_at(90, 146).is_none());
    }

    #[test]
    fn front_light_shadows_behind_and_penumbra_grows() {
        let c = box_caster();
        let g = Ground::assumed();
        // Low and in front (12 degrees above the floor): a long shadow behind the box.
        let l = light(Vec3::new(0.0, -0.15, 0.99));
        let hard = ShadowSettings {
            softness: 0.0,
            ..ShadowSettings::default()
        };
        let soft = ShadowSettings {
            softness: 3.0,
            ..ShadowSettings::default()
        };
        let a = cast(&c, &g, &l, LightColors::default(), hard, (300, 200), 1000).unwrap();
        let b = cast(&c, &g, &l, LightColors::default(), soft, (300, 200), 1000).unwrap();
        let (ma, mb) = (a.full_matte(300, 200), b.full_matte(300, 200));
        // Behind the box (above its top in the image) a shadow; in front of it only the contact shadow.
        let tip = c.contact + shadow_step(l.unit_direction(), g.normal).y * c.height();
        assert!(tip < c.top, "shadow behind: tip {tip}");
        let y = (tip + 6.0) as usize;
        assert!(ma.get(150, y) > 0.5);
        assert!(ma.get(150, 170) < 0.05);
        // Softer: the edge beside the far end of the shadow spreads out.
        let edge_a = ma.get(124, y);
        let edge_b = mb.get(124, y);
        assert!(edge_b > edge_a, "{edge_a} {edge_b}");
    }

    #[test]
    fn full_shadow_keeps_the_ambient_term() {
        let c = box_caster();
        let g = Ground::assumed();
        let l = Light::new(Vec3::new(-0.8, 0.6, 0.1), 2.0, 0.5);
        let settings = ShadowSettings {
            opacity: 1.0,
            softness: 0.0,
            ..ShadowSettings::default()
        };
        let s = cast(
            &c,
            &g,
            &l,
            LightColors::default(),
            settings,
            (300, 200),
            1000,
        )
        .unwrap();
        let d = s.darkening_at(192, 147).unwrap();
        let direct = 2.0 * g.normal.dot(l.unit_direction()).max(0.0);
        let want = 1.0 - 0.5 / (0.5 + direct);
        assert!((d[0] - want).abs() < 0.02, "{d:?} vs {want}");
        // Coloured light: the shadow takes the direct colour away, leaving the ambient colour.
        let cols = LightColors {
            direct: [1.0, 0.8, 0.5],
            ambient: [0.5, 0.7, 1.0],
        };
        let s = cast(&c, &g, &l, cols, settings, (300, 200), 1000).unwrap();
        let d = s.darkening_at(192, 147).unwrap();
        assert!(d[0] > d[2], "warm light lost more in red: {d:?}");
    }

    #[test]
    fn off_zero_opacity_and_no_light_cast_nothing() {
        let c = box_caster();
        let g = Ground::assumed();
        let l = light(Vec3::new(-0.8, 0.6, 0.1));
        let off = ShadowSettings {
            enabled: false,
            ..ShadowSettings::default()
        };
        assert!(cast(&c, &g, &l, LightColors::default(), off, (300, 200), 1000).is_none());
        let clear = ShadowSettings {
            opacity: 0.0,
            ..ShadowSettings::default()
        };
        assert!(cast(&c, &g, &l, LightColors::default(), clear, (300, 200), 1000).is_none());
        let nan = ShadowSettings {
            opacity: f32::NAN,
            softness: f32::INFINITY,
            enabled: true,
        };
        assert!(cast(&c, &g, &l, LightColors::default(), nan, (300, 200), 1000).is_some());
        let dark = Light::new(Vec3::Y, 0.0, 0.0);
        assert!(cast(
            &c,
            &g,
            &dark,
            LightColors::default(),
            ShadowSettings::default(),
            (300, 200),
            1000
        )
        .is_none());
    }

    #[test]
    fn ground_from_scene_normals_and_walls() {
        let c = box_caster();
        // Floor below row 100 (normal tilted 30 degrees), frontal wall above.
        let floor = assumed_normal();
        let mut n = Normals::filled(150, 100, Vec3::Z);
        for y in 50..100 {
            for x in 0..150 {
                n.set(x, y, floor);
            }
        }
        let g = Ground::find(&n, (300, 200), &c).unwrap();
        assert_eq!(g.source, GroundSource::Scene);
        assert!((g.normal - floor).length() < 1e-4);
        assert_eq!(g.has_wall(0.0, 300.0), Some(100.0));
        // A front light throws the shadow up the wall behind the box.
        let l = light(Vec3::new(0.0, 0.0, 1.0));
        let s = cast_default(&c, &g, &l);
        let m = s.full_matte(300, 200);
        // 30 degrees above the floor: the top's shadow climbs 10..20 px up the wall.
        assert!(m.get(150, 90) > 0.3, "on the wall: {}", m.get(150, 90));
        assert!(
            m.get(150, 70) < 0.1,
            "above the top's shadow (penumbra only): {}",
            m.get(150, 70)
        );
        // Normals that face the camera everywhere: assumed floor.
        let flat = Normals::filled(150, 100, Vec3::Z);
        assert_eq!(
            Ground::find(&flat, (300, 200), &c).unwrap().source,
            GroundSource::Assumed
        );
        // A floor that is elsewhere: none under the object.
        let mut high = Normals::filled(150, 100, Vec3::Z);
        for y in 0..20 {
            for x in 0..150 {
                high.set(x, y, Vec3::Y);
            }
        }
        assert_eq!(Ground::find(&high, (300, 200), &c).unwrap_err(), NoGround);
    }

    #[test]
    fn object_at_the_frame_edge_stays_finite() {
        // The box's base is the image's last row and it touches the left edge.
        let rect = Rect {
            x: 0,
            y: 0,
            width: 60,
            height: 80,
        };
        let mask = rect_mask((60, 80), 0..30, 20..80);
        let c = Caster::new(&mask, rect).unwrap();
        assert_eq!(c.contact, 80.0);
        for dir in [
            Vec3::new(0.9, 0.3, 0.1),
            Vec3::new(-0.9, 0.3, 0.1),
            Vec3::new(0.0, 0.2, 1.0),
            Vec3::Y,
        ] {
            if let Some(s) = cast(
                &c,
                &Ground::assumed(),
                &light(dir),
                LightColors::default(),
                ShadowSettings::default(),
                (60, 80),
                64,
            ) {
                assert!(s.rect.x + s.rect.width <= 60 && s.rect.y + s.rect.height <= 80);
                assert!(s
                    .matte
                    .data
                    .iter()
                    .all(|v| v.is_finite() && (0.0..=1.0).contains(v)));
                assert!(s.darkening.data.iter().flatten().all(|v| v.is_finite()));
            }
        }
    }
}
