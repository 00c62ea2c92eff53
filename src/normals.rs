//! Camera-space surface normals (x right, y up, z toward the viewer).
//!
//! The built-in estimator is classical: an object's normals come from
//! inflating its silhouette (a height field that is a circular arc across the
//! mask, so normals lie in the image plane at the silhouette and face the
//! viewer in the middle) plus a small relief from its own shading; a scene's
//! normals come from a ground-plane layout prior (frontal wall above a
//! detected horizontal junction, a floor facing up below it), optionally with
//! a linear shape-from-shading detail term. Image rows go down, camera y goes up:
//! a height field `h(x, row)` has the normal `normalize(-dh/dx, +dh/drow, 1)`.

use glam::{Quat, Vec3};
use rayon::prelude::*;

use crate::buffer::{bounding_box, Image, Normals, Plane, Rect, Rgb};
use crate::error::{Error, Result};
use crate::filter;

/// A method that estimates normals for a scene and for a masked object.
pub trait NormalsEstimator: Send + Sync {
    /// A short name for logs and the status bar.
    fn name(&self) -> &str;
    /// Normals of every pixel of a scene photo, good enough for the light fit.
    fn scene_normals(&self, image: &Rgb, shading: &Plane) -> Result<Normals>;
    /// Normals of the object selected by the soft `mask` (\[0,1\]); outside the
    /// mask the values are scene normals of the surroundings.
    fn object_normals(&self, image: &Rgb, shading: &Plane, mask: &Plane) -> Result<Normals>;
}

/// How a silhouette is inflated into a height field.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Inflation {
    /// `h = sqrt(d (2R - d))` of the Euclidean distance `d` to the silhouette
    /// (`R` its maximum), medial-axis creases smoothed: exact for a disc (a
    /// sphere) and for a long band (a cylinder seen side-on).
    Distance,
    /// `h = sqrt(4u)` where `-lap(u) = 1` inside the mask and `u = 0` outside
    /// (Johnston's "Lumo" style inflation): exact for discs and ellipses
    /// (spheres and ellipsoids), smooth everywhere, rounder on long shapes.
    /// The default: about 1.3 degrees lower mean error than `Distance` on
    /// `synthetic::standard_set()` (tests/estimators.rs).
    #[default]
    Poisson,
}

/// Classical normals: silhouette inflation for objects, layout prior plus
/// linear shape from shading for scenes.
///
/// Object assumptions: the object is a rounded solid whose silhouette is its
/// occluding contour (normals perpendicular to the view there) and whose depth
/// across is about its width; flat faces (boxes), holes seen through, and
/// concavities come out rounded. Fine relief follows "brighter is nearer"
/// (high-pass of log shading), which is only right for diffuse, frontally lit
/// detail. Scene assumptions are those of [`scene_normals`](Self::scene_normals).
#[derive(Clone, Debug)]
pub struct ClassicalNormals {
    /// Silhouette inflation profile.
    pub inflation: Inflation,
    /// Gaussian sigma that removes medial-axis creases of the distance field,
    /// as a fraction of the largest distance ([`Inflation::Distance`] only).
    pub crease_smoothing: f32,
    /// Height in pixels of the shading relief per unit of high-passed log
    /// shading, as a fraction of the object's largest inner distance.
    pub detail: f32,
    /// Sigma in pixels of the high-pass that isolates the shading relief.
    pub detail_sigma: f32,
    /// Assumed camera pitch (degrees down): floors get the normal
    /// `(0, cos p, sin p)`.
    pub floor_pitch_deg: f32,
    /// Fraction of the columns (0..1) a horizontal edge must cross to be taken
    /// as the wall/floor junction.
    pub horizon_min_score: f32,
    /// Strength of the linear shape-from-shading detail in scenes (0 = layout
    /// only, the default: on `synthetic::standard_set()` the detail raised the
    /// scene-normal error from 4.0 to 4.6..10 degrees and did not improve the
    /// fitted light direction, because its light tilt and amplitude are only
    /// as good as the Retinex shading they are read from).
    pub sfs_strength: f32,
    /// Scale (fraction of the short side) of the local mean that shading deviations are measured from.
    pub sfs_scale: f32,
    /// Project the shape-from-shading slopes onto an integrable height field.
    pub sfs_integrable: bool,
}

impl Default for ClassicalNormals {
    fn default() -> Self {
        Self {
            inflation: Inflation::Poisson,
            crease_smoothing: 0.15,
            detail: 0.02,
            detail_sigma: 2.0,
            floor_pitch_deg: 30.0,
            horizon_min_score: 0.5,
            sfs_strength: 0.0,
            sfs_scale: 0.08,
            sfs_integrable: true,
        }
    }
}

// ---------------------------------------------------------------------------
// Distance transform

/// Large "infinite" squared distance for the transform.
const FAR: f64 = 1e20;

/// Felzenszwalb and Huttenlocher's 1-D squared distance transform of the
/// sampled function `f` (lower envelope of parabolas), written into `out`.
fn edt_1d(f: &[f64], out: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    if n == 0 {
        return;
    }
    let mut k = 0usize;
    v[0] = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        let fq = f[q] + (q * q) as f64;
        let parabola = |p: usize| (fq - (f[p] + (p * p) as f64)) / (2.0 * (q as f64 - p as f64));
        let mut s = parabola(v[k]);
        // z[0] is -inf, so k never goes below 0.
        while s <= z[k] {
            k -= 1;
            s = parabola(v[k]);
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f64::INFINITY;
    }
    k = 0;
    for (q, o) in out.iter_mut().enumerate() {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let d = q as f64 - v[k] as f64;
        *o = d * d + f[v[k]];
    }
}

/// Euclidean distance (pixels) from each pixel where `inside` holds to the
/// nearest pixel where it does not; 0 outside. Pixels beyond the image border
/// count as outside, so a full mask gives the distance to the border.
/// Felzenszwalb and Huttenlocher's separable exact transform, O(pixels).
#[must_use]
pub fn distance_transform(inside: &Image<bool>) -> Plane {
    let (w, h) = (inside.width, inside.height);
    if w == 0 || h == 0 {
        return Plane::filled(w, h, 0.0);
    }
    // Padded by one outside pixel on every side.
    let (pw, ph) = (w + 2, h + 2);
    let mut g = vec![0.0f64; pw * ph];
    for y in 0..h {
        for x in 0..w {
            if inside.get(x, y) {
                g[(y + 1) * pw + x + 1] = FAR;
            }
        }
    }
    // Columns.
    let cols: Vec<Vec<f64>> = (0..pw)
        .into_par_iter()
        .map(|x| {
            let f: Vec<f64> = (0..ph).map(|y| g[y * pw + x]).collect();
            let mut out = vec![0.0; ph];
            let mut v = vec![0usize; ph];
            let mut z = vec![0.0f64; ph + 1];
            edt_1d(&f, &mut out, &mut v, &mut z);
            out
        })
        .collect();
    for (x, col) in cols.iter().enumerate() {
        for (y, &d) in col.iter().enumerate() {
            g[y * pw + x] = d;
        }
    }
    // Rows.
    let mut out = Plane::filled(w, h, 0.0);
    out.data.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        let f = &g[(y + 1) * pw..(y + 2) * pw];
        let mut d = vec![0.0; pw];
        let mut v = vec![0usize; pw];
        let mut z = vec![0.0f64; pw + 1];
        edt_1d(f, &mut d, &mut v, &mut z);
        for (x, o) in row.iter_mut().enumerate() {
            *o = d[x + 1].sqrt() as f32;
        }
    });
    out
}

// ---------------------------------------------------------------------------
// Inflation

/// `u` with `-lap(u) = 1` on the pixels where `inside` holds and `u = 0` on
/// all others (Dirichlet), by conjugate gradients. Pixel units.
fn poisson_inflate(inside: &Image<bool>) -> Plane {
    let (w, h) = (inside.width, inside.height);
    let n = w * h;
    let mut u = vec![0.0f64; n];
    let apply = |x: &[f64], out: &mut [f64]| {
        out.par_chunks_mut(w).enumerate().for_each(|(yy, row)| {
            for (xx, o) in row.iter_mut().enumerate() {
                let i = yy * w + xx;
                if !inside.data[i] {
                    *o = 0.0;
                    continue;
                }
                let mut s = 4.0 * x[i];
                if xx > 0 {
                    s -= x[i - 1];
                }
                if xx + 1 < w {
                    s -= x[i + 1];
                }
                if yy > 0 {
                    s -= x[i - w];
                }
                if yy + 1 < h {
                    s -= x[i + w];
                }
                *o = s;
            }
        });
    };
    let mut r: Vec<f64> = inside
        .data
        .iter()
        .map(|&b| f64::from(u8::from(b)))
        .collect();
    let mut p = r.clone();
    let mut ap = vec![0.0f64; n];
    let mut rr: f64 = r.iter().map(|v| v * v).sum();
    let tol = rr * 1e-12;
    for _ in 0..4 * (w + h) + 50 {
        if rr <= tol || rr == 0.0 {
            break;
        }
        apply(&p, &mut ap);
        let pap: f64 = p.iter().zip(&ap).map(|(a, b)| a * b).sum();
        if pap <= 0.0 {
            break;
        }
        let alpha = rr / pap;
        for i in 0..n {
            u[i] += alpha * p[i];
            r[i] -= alpha * ap[i];
        }
        let rr_new: f64 = r.iter().map(|v| v * v).sum();
        let beta = rr_new / rr;
        rr = rr_new;
        for i in 0..n {
            p[i] = r[i] + beta * p[i];
        }
    }
    Plane {
        width: w,
        height: h,
        data: u.into_iter().map(|v| v.max(0.0) as f32).collect(),
    }
}

/// Longest side of the grid the Poisson inflation is solved on.
const POISSON_GRID: usize = 160;

impl ClassicalNormals {
    /// Height field (pixels, toward the viewer) of the inflated silhouette
    /// `inside` (a crop); 0 outside. Also returns the largest inner distance.
    #[must_use]
    pub fn inflate(&self, inside: &Image<bool>) -> (Plane, f32) {
        let d = distance_transform(inside);
        // Distance to the silhouette line, half a pixel before the outside centres.
        let d = d.map(|v| (v - 0.5).max(0.0));
        let radius = d.min_max().1.max(0.5);
        match self.inflation {
            Inflation::Distance => {
                let sigma = self.crease_smoothing * radius;
                let d = if sigma >= 0.5 {
                    let weight = inside.map(|b| f32::from(u8::from(b)));
                    let smooth = filter::masked_blur(&d, &weight, sigma, 0.0);
                    // Keep the exact distance near the silhouette (its slope
                    // makes the rim normals horizontal), smooth creases inside.
                    d.zip_map(&smooth, |v, s| {
                        let t = smoothstep(0.0, 2.0 * sigma, v);
                        (t * s + (1.0 - t) * v).min(radius)
                    })
                } else {
                    d
                };
                let hgt = d.zip_map(inside, |v, b| {
                    if b {
                        (v * (2.0 * radius - v)).max(0.0).sqrt()
                    } else {
                        0.0
                    }
                });
                (hgt, radius)
            }
            Inflation::Poisson => {
                let (w, h) = (inside.width, inside.height);
                let long = w.max(h);
                let (cw, ch) = if long > POISSON_GRID {
                    crate::resample::fit_within(w, h, POISSON_GRID)
                } else {
                    (w, h)
                };
                let fine = inside.map(|b| f32::from(u8::from(b)));
                let coarse = crate::resample::resize_plane(&fine, cw, ch).map(|v| v > 0.5);
                let u = poisson_inflate(&coarse);
                let s2 = (w as f32 / cw as f32) * (h as f32 / ch as f32);
                let u = crate::resample::resize_plane(&u, w, h);
                let hgt = u.zip_map(inside, |v, b| {
                    if b {
                        (4.0 * v.max(0.0) * s2).sqrt()
                    } else {
                        0.0
                    }
                });
                (hgt, radius)
            }
        }
    }
}

fn smoothstep(lo: f32, hi: f32, v: f32) -> f32 {
    if hi <= lo {
        return if v >= hi { 1.0 } else { 0.0 };
    }
    let t = ((v - lo) / (hi - lo)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Normals of the height field `h` (pixels toward the viewer, rows down):
/// `normalize(-dh/dx, +dh/drow, 1)` by central differences.
#[must_use]
pub fn height_to_normals(h: &Plane) -> Normals {
    let (w, ht) = (h.width, h.height);
    let mut out = Normals::filled(w, ht, Vec3::Z);
    out.data
        .par_chunks_mut(w.max(1))
        .enumerate()
        .for_each(|(y, row)| {
            for (x, n) in row.iter_mut().enumerate() {
                let (xi, yi) = (x as isize, y as isize);
                let dx = (h.get_clamped(xi + 1, yi) - h.get_clamped(xi - 1, yi)) * 0.5;
                let dy = (h.get_clamped(xi, yi + 1) - h.get_clamped(xi, yi - 1)) * 0.5;
                let v = Vec3::new(-dx, dy, 1.0);
                *n = if v.is_finite() {
                    v.normalize_or(Vec3::Z)
                } else {
                    Vec3::Z
                };
            }
        });
    out
}

fn check_size(what: &str, w: usize, h: usize, image: &Rgb) -> Result<()> {
    if (w, h) == (image.width, image.height) {
        Ok(())
    } else {
        Err(Error::Invalid(format!(
            "{what} is {w}x{h} but the image is {}x{}",
            image.width, image.height
        )))
    }
}

fn log_plane(shading: &Plane) -> Plane {
    shading.map(|s| if s.is_finite() { s.max(1e-6).ln() } else { 0.0 })
}

// ---------------------------------------------------------------------------
// Scene layout

/// Rows `[first, last]` searched for the wall/floor junction, as fractions of the height.
const HORIZON_SEARCH: (f32, f32) = (0.15, 0.92);

impl ClassicalNormals {
    /// The first floor row: the topmost horizontal edge (a log-luminance or
    /// chromaticity step between consecutive rows) that crosses at least
    /// `horizon_min_score` of the columns and 70% of the best such edge's
    /// columns; `None` when there is none.
    #[must_use]
    pub fn detect_horizon(&self, image: &Rgb) -> Option<usize> {
        let (w, h) = (image.width, image.height);
        if w < 2 || h < 4 {
            return None;
        }
        let mean = image
            .data
            .iter()
            .map(|p| crate::color::luminance(*p))
            .sum::<f32>()
            / image.len() as f32;
        let eps = (1e-3 * mean).max(1e-9);
        let feat = |p: [f32; 3]| {
            let p = p.map(|v| if v.is_finite() { v.max(0.0) } else { 0.0 });
            let s = p[0] + p[1] + p[2] + 3.0 * eps;
            (
                (crate::color::luminance(p) + eps).ln(),
                [p[0] / s, p[1] / s, p[2] / s],
            )
        };
        let lo = ((h as f32 * HORIZON_SEARCH.0) as usize).max(1);
        let hi = ((h as f32 * HORIZON_SEARCH.1) as usize).min(h - 1);
        let score: Vec<f32> = (0..h)
            .into_par_iter()
            .map(|y| {
                if y < lo || y > hi {
                    return 0.0;
                }
                let mut count = 0usize;
                for x in 0..w {
                    let (la, ca) = feat(image.get(x, y - 1));
                    let (lb, cb) = feat(image.get(x, y));
                    let dc = (ca[0] - cb[0]).abs() + (ca[1] - cb[1]).abs() + (ca[2] - cb[2]).abs();
                    if (la - lb).abs() + 2.0 * dc > 0.08 {
                        count += 1;
                    }
                }
                count as f32 / w as f32
            })
            .collect();
        let best = score.iter().copied().fold(0.0f32, f32::max);
        if best < self.horizon_min_score {
            return None;
        }
        let need = (0.7 * best).max(self.horizon_min_score);
        (lo..=hi).find(|&y| {
            score[y] >= need
                && (y.saturating_sub(2)..=(y + 2).min(h - 1)).all(|k| score[k] <= score[y])
        })
    }

    /// The layout prior's floor normal `(0, cos p, sin p)`.
    #[must_use]
    pub fn floor_normal(&self) -> Vec3 {
        let p = self.floor_pitch_deg.clamp(0.0, 90.0).to_radians();
        Vec3::new(0.0, p.cos(), p.sin())
    }

    /// Linear shape-from-shading slopes `(dh/dx, dh/drow)` of a region.
    ///
    /// Pentland's linearisation of Lambertian shading: a small tilt `t` of the
    /// normal changes `ln S` by about `t` times the cotangent of the light's
    /// slant, here taken as 45 degrees, toward the light's image-plane
    /// direction (tilt), which is estimated as in Lee and Rosenfeld from the
    /// mean shading gradient (ignoring steps larger than 0.2 in `ln S`). The
    /// deviation of `ln S` from its local mean over the region becomes a
    /// surface tilt toward the light tilt; the slopes are then made integrable
    /// by least-squares integration ([`crate::poisson`]).
    fn sfs_slopes(&self, log_s: &Plane, region: &Plane) -> (Plane, Plane) {
        let (w, h) = (log_s.width, log_s.height);
        // Light tilt from the mean shading gradient (camera axes: x right, y up).
        let (mut sx, mut sy) = (0.0f64, 0.0f64);
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                if region.data[i] <= 0.5 {
                    continue;
                }
                if x + 1 < w && region.data[i + 1] > 0.5 {
                    let d = log_s.data[i + 1] - log_s.data[i];
                    if d.abs() < 0.2 {
                        sx += f64::from(d);
                    }
                }
                if y + 1 < h && region.data[i + w] > 0.5 {
                    let d = log_s.data[i + w] - log_s.data[i];
                    if d.abs() < 0.2 {
                        sy -= f64::from(d);
                    }
                }
            }
        }
        let norm = (sx * sx + sy * sy).sqrt();
        let zero = Plane::filled(w, h, 0.0);
        if norm < 1e-9 {
            return (zero.clone(), zero);
        }
        let (cx, cy) = ((sx / norm) as f32, (sy / norm) as f32);
        let sigma = self.sfs_scale * w.min(h) as f32;
        let local = filter::masked_blur(log_s, region, sigma.max(1.0), 0.0);
        let k = self.sfs_strength;
        // A normal tilted by `dev` toward (cx, cy): -dh/dx = dev cx, +dh/drow = dev cy.
        let dev: Vec<f32> = log_s
            .data
            .iter()
            .zip(&local.data)
            .zip(&region.data)
            .map(|((&s, &m), &r)| {
                if r > 0.5 {
                    (k * (s - m)).clamp(-0.5, 0.5)
                } else {
                    0.0
                }
            })
            .collect();
        let gx = Plane {
            width: w,
            height: h,
            data: dev.iter().map(|d| -d * cx).collect(),
        };
        let gy = Plane {
            width: w,
            height: h,
            data: dev.iter().map(|d| d * cy).collect(),
        };
        if !self.sfs_integrable {
            return (gx, gy);
        }
        let hgt = crate::poisson::integrate_gradients(&gx, &gy);
        // Slopes of the integrable height, kept inside the region.
        let mut px = Plane::filled(w, h, 0.0);
        let mut py = Plane::filled(w, h, 0.0);
        for y in 0..h {
            for x in 0..w {
                let (xi, yi) = (x as isize, y as isize);
                px.set(
                    x,
                    y,
                    (hgt.get_clamped(xi + 1, yi) - hgt.get_clamped(xi - 1, yi)) * 0.5,
                );
                py.set(
                    x,
                    y,
                    (hgt.get_clamped(xi, yi + 1) - hgt.get_clamped(xi, yi - 1)) * 0.5,
                );
            }
        }
        (px, py)
    }
}

impl NormalsEstimator for ClassicalNormals {
    fn name(&self) -> &str {
        "classical (silhouette inflation + shading)"
    }

    /// Scene normals from a layout prior plus linear shape from shading.
    ///
    /// Assumes a camera pitched `floor_pitch_deg` down at a room or street: a
    /// frontal wall (normal `+z`) above the wall/floor junction, found as the
    /// topmost horizontal edge that crosses most columns
    /// ([`detect_horizon`](ClassicalNormals::detect_horizon)), and a floor with
    /// normal [`floor_normal`](ClassicalNormals::floor_normal) below it;
    /// without such an edge the whole photo is taken as frontal. When
    /// [`sfs_strength`](ClassicalNormals::sfs_strength) is above 0, on each
    /// part Pentland's linear shape from shading adds the tilt that the
    /// shading's deviation from its local mean implies (light tilt from the
    /// mean shading gradient, slant assumed 45 degrees). With the layout alone
    /// the normals take two values, so a light fit can tell the vertical light
    /// component from the frontal one but not the horizontal one nor ambient
    /// from frontal light; objects in the photo are not seen. Fails on side walls, ceilings,
    /// tilted cameras (the junction must be horizontal), floors whose tile or
    /// plank rows are stronger than the junction, scenes without a floor
    /// (close-ups, landscapes with hills), and where albedo leaks into shading
    /// (seen as false relief).
    fn scene_normals(&self, image: &Rgb, shading: &Plane) -> Result<Normals> {
        check_size("shading", shading.width, shading.height, image)?;
        let (w, h) = (image.width, image.height);
        if w == 0 || h == 0 {
            return Ok(Normals::filled(w, h, Vec3::Z));
        }
        let horizon = self.detect_horizon(image).unwrap_or(h);
        let floor = self.floor_normal();
        let log_s = log_plane(shading);
        let mut out = Normals::filled(w, h, Vec3::Z);
        let parts = [(0usize, horizon, Vec3::Z), (horizon, h, floor)];
        for (y0, y1, base) in parts {
            if y1 <= y0 {
                continue;
            }
            let rot = Quat::from_rotation_arc(Vec3::Z, base);
            let region = Plane {
                width: w,
                height: h,
                data: (0..w * h)
                    .map(|i| f32::from(u8::from((y0..y1).contains(&(i / w)))))
                    .collect(),
            };
            let (px, py) = if self.sfs_strength > 0.0 {
                self.sfs_slopes(&log_s, &region)
            } else {
                (Plane::filled(w, h, 0.0), Plane::filled(w, h, 0.0))
            };
            for i in y0 * w..y1 * w {
                let local = Vec3::new(-px.data[i], py.data[i], 1.0).normalize_or(Vec3::Z);
                out.data[i] = (rot * local).normalize_or(base);
            }
        }
        Ok(out)
    }

    /// Object normals by silhouette inflation plus shading relief, blended by
    /// the soft mask with [`scene_normals`](ClassicalNormals::scene_normals)
    /// of the surroundings: `normalize(a n_object + (1 - a) n_scene)`.
    fn object_normals(&self, image: &Rgb, shading: &Plane, mask: &Plane) -> Result<Normals> {
        check_size("mask", mask.width, mask.height, image)?;
        check_size("shading", shading.width, shading.height, image)?;
        let scene = self.scene_normals(image, shading)?;
        let Some(bbox) = bounding_box(mask, 0.5) else {
            return Ok(scene);
        };
        let (w, h) = (image.width, image.height);
        // Work on the object's box plus a margin (outside pixels for the transform).
        let rect = bbox.expanded(2, w, h);
        let m = mask.crop(rect);
        let inside = m.map(|a| a > 0.5);
        let (mut hgt, radius) = self.inflate(&inside);
        if self.detail > 0.0 {
            let log_s = log_plane(&shading.crop(rect));
            let weight = inside.map(|b| f32::from(u8::from(b)));
            let low = filter::masked_blur(&log_s, &weight, self.detail_sigma, 0.0);
            let amp = self.detail * radius;
            hgt = Plane {
                width: hgt.width,
                height: hgt.height,
                data: hgt
                    .data
                    .iter()
                    .zip(log_s.data.iter().zip(&low.data))
                    .zip(&inside.data)
                    .map(|((&v, (&s, &l)), &b)| if b { v + amp * (s - l) } else { v })
                    .collect(),
            };
        }
        let obj = height_to_normals(&hgt);
        Ok(blend_into(&scene, &obj, mask, rect))
    }
}

/// `scene` with the crop `obj` at `rect` blended in by `mask`.
fn blend_into(scene: &Normals, obj: &Normals, mask: &Plane, rect: Rect) -> Normals {
    let mut out = scene.clone();
    for y in 0..rect.height {
        for x in 0..rect.width {
            let (gx, gy) = (rect.x + x, rect.y + y);
            let a = mask.get(gx, gy);
            let a = if a.is_finite() {
                a.clamp(0.0, 1.0)
            } else {
                0.0
            };
            if a <= 0.0 {
                continue;
            }
            let s = scene.get(gx, gy);
            let n = (obj.get(x, y) * a + s * (1.0 - a)).normalize_or(s);
            out.set(gx, gy, n);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn disc(w: usize, h: usize, cx: f32, cy: f32, r: f32) -> Plane {
        let mut m = Plane::filled(w, h, 0.0);
        for y in 0..h {
            for x in 0..w {
                let d = ((x as f32 + 0.5 - cx).powi(2) + (y as f32 + 0.5 - cy).powi(2)).sqrt();
                m.set(x, y, (r - d + 0.5).clamp(0.0, 1.0));
            }
        }
        m
    }

    #[test]
    fn distance_transform_matches_brute_force() {
        let m = disc(23, 17, 9.0, 8.0, 6.0).map(|a| a > 0.5);
        let d = distance_transform(&m);
        for y in 0..17 {
            for x in 0..23 {
                let mut best = f32::INFINITY;
                for yy in -1..=17i32 {
                    for xx in -1..=23i32 {
                        let out = xx < 0
                            || yy < 0
                            || xx >= 23
                            || yy >= 17
                            || !m.get(xx as usize, yy as usize);
                        if out {
                            best = best.min(
                                ((xx - x as i32).pow(2) as f32 + (yy - y as i32).pow(2) as f32)
                                    .sqrt(),
                            );
                        }
                    }
                }
                let want = if m.get(x, y) { best } else { 0.0 };
                assert!(
                    (d.get(x, y) - want).abs() < 1e-4,
                    "{x},{y}: {} vs {want}",
                    d.get(x, y)
                );
            }
        }
    }

    #[test]
    fn inflated_disc_is_a_sphere() {
        for inflation in [Inflation::Distance, Inflation::Poisson] {
            let est = ClassicalNormals {
                inflation,
                detail: 0.0,
                ..ClassicalNormals::default()
            };
            let (w, h) = (120, 100);
            let m = disc(w, h, 60.0, 50.0, 30.0);
            let img = Rgb::filled(w, h, [0.5; 3]);
            let s = Plane::filled(w, h, 1.0);
            let n = est.object_normals(&img, &s, &m).unwrap();
            assert!(n
                .data
                .iter()
                .all(|v| v.is_finite() && (v.length() - 1.0).abs() < 1e-4));
            let c = n.get(60, 50);
            assert!(c.z > 0.97, "{inflation:?} centre {c}");
            let right = n.get(88, 50);
            assert!(
                right.x > 0.8 && right.y.abs() < 0.1,
                "{inflation:?} right rim {right}"
            );
            let left = n.get(31, 50);
            assert!(left.x < -0.8, "{inflation:?} left rim {left}");
            // Row 21 is near the top of the disc: normal points UP (camera y).
            let top = n.get(60, 21);
            assert!(
                top.y > 0.8 && top.x.abs() < 0.1,
                "{inflation:?} top rim {top}"
            );
            let bottom = n.get(60, 78);
            assert!(bottom.y < -0.8, "{inflation:?} bottom rim {bottom}");
            // Half way to the rim the sphere's normal is about 30 degrees off z.
            let mid = n.get(75, 50);
            assert!((mid.x - 0.5).abs() < 0.12, "{inflation:?} mid {mid}");
            // Outside the disc: scene normals (frontal on a flat image).
            assert!(n.get(2, 2).z > 0.99);
        }
    }

    #[test]
    fn degenerate_masks_and_sizes() {
        let est = ClassicalNormals::default();
        for (w, h) in [(0, 0), (1, 1), (1, 7), (9, 1), (13, 11)] {
            let img = Rgb::filled(w, h, [0.3; 3]);
            let s = Plane::filled(w, h, 0.3);
            for a in [0.0, 1.0, 0.5, 0.7] {
                let m = Plane::filled(w, h, a);
                let n = est.object_normals(&img, &s, &m).unwrap();
                assert_eq!(n.len(), w * h);
                assert!(n
                    .data
                    .iter()
                    .all(|v| v.is_finite() && (v.length() - 1.0).abs() < 1e-4));
            }
            let n = est.scene_normals(&img, &s).unwrap();
            assert!(n
                .data
                .iter()
                .all(|v| v.is_finite() && (v.length() - 1.0).abs() < 1e-4));
        }
        // NaN shading and mask values are tolerated.
        let img = Rgb::filled(8, 8, [0.3; 3]);
        let mut s = Plane::filled(8, 8, f32::NAN);
        s.set(1, 1, -3.0);
        let mut m = Plane::filled(8, 8, 1.0);
        m.set(0, 0, f32::NAN);
        let n = est.object_normals(&img, &s, &m).unwrap();
        assert!(n.data.iter().all(|v| v.is_finite()));
        // Size mismatch is an error, not a panic.
        assert!(est
            .object_normals(&img, &s, &Plane::filled(3, 3, 1.0))
            .is_err());
    }

    #[test]
    fn horizon_and_floor_are_found() {
        let s = crate::synthetic::scene(
            crate::synthetic::SceneKind::Sphere,
            160,
            120,
            Vec3::new(0.3, 0.6, 0.7),
            0.2,
            11,
        );
        let est = ClassicalNormals::default();
        let y = est.detect_horizon(&s.image).unwrap();
        // The truth: the first row whose left-most pixel is floor.
        let truth = (0..120).find(|&r| s.normals.get(0, r).y > 0.3).unwrap();
        assert!(y.abs_diff(truth) <= 1, "{y} vs {truth}");
        let n = est.scene_normals(&s.image, &s.shading).unwrap();
        assert!(n.get(0, 119).y > 0.5);
        assert!(n.get(0, 0).z > 0.9);
    }

    /// `cargo test --release --lib timing -- --ignored --nocapture`
    #[test]
    #[ignore = "timing; run in release"]
    fn timing_1mp() {
        let s = crate::synthetic::scene(
            crate::synthetic::SceneKind::Blob,
            1216,
            832,
            Vec3::new(0.5, 0.5, 0.7),
            0.2,
            5,
        );
        let est = ClassicalNormals::default();
        let t = std::time::Instant::now();
        let n = est.object_normals(&s.image, &s.shading, &s.mask).unwrap();
        let t_obj = t.elapsed();
        let t = std::time::Instant::now();
        let d = crate::depth::DepthEstimator::depth(
            &crate::depth::NormalsIntegratedDepth,
            &s.image,
            &n,
            &s.mask,
        )
        .unwrap();
        eprintln!(
            "object_normals (incl. scene normals) {:.1?}, depth {:.1?} at {}x{}",
            t_obj,
            t.elapsed(),
            d.width,
            d.height
        );
    }
}
