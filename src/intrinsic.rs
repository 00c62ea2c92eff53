//! Intrinsic decomposition `I = A * S` (albedo RGB in \[0,1\], shading >= 0,
//! RGB where the light is coloured: stored as its luminance and a colour).
//!
//! The built-in method is a classical colour Retinex (Land and McCann 1971;
//! Funt, Drew and Brockington 1992, with the chromaticity cue that Tappen,
//! Freeman and Adelson 2005 learn, here as a fixed rule): shading is grey and
//! smooth, albedo is piecewise constant, so a log-luminance gradient across
//! which the chromaticity changes, or which is a step (much larger than the
//! gradients next to it), belongs to albedo and every other gradient to
//! shading. Log shading is the weighted least-squares integral of the
//! shading-classified gradients, with albedo edges nearly cut (so a patch
//! bounded by albedo edges floats freely instead of spreading halos) and a
//! weak grey-world term at the scale of the whole image (Land's large
//! surround) that sets the levels of such patches; albedo is `image / shading`.

use rayon::prelude::*;

use crate::buffer::{Image, Plane, Rgb};
use crate::error::Result;
use crate::filter;

/// Albedo and shading of an image, with `albedo * shading * tint == image`
/// per pixel and channel (DESIGN §1: the light's colour is in the shading).
///
/// The shading is kept as its luminance (what the light fit, the normals
/// and the one-channel networks read) and an optional per-pixel colour: the
/// classical Retinex assumes white light and has none.
#[derive(Clone, Debug)]
pub struct Intrinsic {
    /// Reflectance, linear RGB in \[0,1\].
    pub albedo: Rgb,
    /// Shading luminance, linear, >= 0 (above 1 under bright light).
    pub shading: Plane,
    /// The shading's colour, RGB shading / its luminance (unit luminance);
    /// `None` is white everywhere.
    pub tint: Option<Rgb>,
}

impl Intrinsic {
    /// A decomposition under white light (grey shading).
    #[must_use]
    pub fn grey(albedo: Rgb, shading: Plane) -> Self {
        Self {
            albedo,
            shading,
            tint: None,
        }
    }

    /// The shading's colour at pixel `i` (white without a tint).
    #[inline]
    #[must_use]
    pub fn tint_at(&self, i: usize) -> [f32; 3] {
        self.tint.as_ref().map_or([1.0; 3], |t| t.data[i])
    }

    /// The RGB shading `shading * tint`.
    #[must_use]
    pub fn shading_rgb(&self) -> Rgb {
        match &self.tint {
            Some(t) => t.zip_map(&self.shading, |c, s| c.map(|v| v * s)),
            None => self.shading.map(|s| [s; 3]),
        }
    }

    /// The tint, or white, as an image of the shading's size.
    #[must_use]
    pub fn tint_or_white(&self) -> Rgb {
        self.tint
            .clone()
            .unwrap_or_else(|| Rgb::filled(self.shading.width, self.shading.height, [1.0; 3]))
    }
}

/// A method that splits linear RGB into albedo and shading.
pub trait IntrinsicEstimator: Send + Sync {
    /// A short name for logs and the status bar.
    fn name(&self) -> &str;
    /// Decomposes linear RGB `image`.
    fn decompose(&self, image: &Rgb) -> Result<Intrinsic>;
}

/// Smallest shading value the decomposition returns (keeps `image / shading` finite).
pub const MIN_SHADING: f32 = 1e-5;

/// Classical colour Retinex with soft gradient classification.
///
/// Assumes grey (white) light, Lambertian surfaces, albedo that is piecewise
/// constant, and shading that varies smoothly except where it crosses an
/// edge the classifier can see. A gradient is called albedo with weight
/// `max(smoothstep(chroma change), smoothstep(step-ness))`. The shading part
/// is integrated twice: exactly with uniform weights at full resolution
/// ([`crate::poisson::integrate_gradients`], fine detail), and with albedo
/// edges down-weighted to [`cut_weight`](Self::cut_weight) plus the grey-world
/// term, by conjugate gradients preconditioned with the DCT solver, on a grid
/// of at most [`coarse_side`](Self::coarse_side) pixels (global structure,
/// which makes the result resolution-independent); the coarse correction is
/// upsampled with a guided filter that follows the image's edges.
///
/// Albedo scale rule: shading is scaled so that the
/// [`albedo_percentile`](Self::albedo_percentile) of the albedo's largest
/// channel equals [`albedo_target`](Self::albedo_target); then shading is
/// raised to the pixel's largest channel wherever that keeps albedo <= 1.
///
/// Fails (by design) on smooth albedo gradients (taken as shading), on grey
/// albedo edges that are not sharp steps, on coloured light, and at
/// occlusion boundaries, where a shading discontinuity coincides with a colour
/// edge: the levels on either side then come from the grey-world prior, which
/// is wrong when a large region is darker or lighter than the rest.
#[derive(Clone, Debug)]
pub struct RetinexDecomposer {
    /// L1 change of chromaticity `rgb / (r+g+b)` where a gradient starts to count as albedo.
    pub chroma_low: f32,
    /// L1 chromaticity change where a gradient is fully albedo.
    pub chroma_high: f32,
    /// Step-ness (`|d ln lum|` in excess of the mean of the gradients two
    /// pixels before and after along the same direction) where a gradient
    /// starts to count as albedo.
    pub step_low: f32,
    /// Step-ness where a gradient is fully albedo.
    pub step_high: f32,
    /// Least-squares weight of a fully albedo gradient on the coarse grid (1
    /// for shading); sets how strongly patches stay continuous with their
    /// surroundings against the grey-world term.
    pub cut_weight: f32,
    /// Screening length of the grey-world term (log shading pulled toward log
    /// luminance at scales beyond it), as a multiple of the short side; 0 = off.
    pub gray_world_scale: f32,
    /// Conjugate-gradient iterations of the weighted integration (0 = only
    /// the uniform integration, no grey-world term).
    pub iterations: usize,
    /// Long side of the grid of the weighted integration.
    pub coarse_side: usize,
    /// Percentile (0..1) of albedo max-channel that is mapped to `albedo_target`.
    pub albedo_percentile: f32,
    /// Value of that percentile after scaling.
    pub albedo_target: f32,
}

impl Default for RetinexDecomposer {
    fn default() -> Self {
        Self {
            chroma_low: 0.01,
            chroma_high: 0.04,
            step_low: 0.06,
            step_high: 0.15,
            cut_weight: 1e-3,
            gray_world_scale: 1.0,
            iterations: 60,
            coarse_side: 256,
            albedo_percentile: 0.98,
            albedo_target: 0.9,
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

/// Replaces NaN, infinite and negative channels by 0.
fn sanitize(p: [f32; 3]) -> [f32; 3] {
    p.map(|v| if v.is_finite() && v > 0.0 { v } else { 0.0 })
}

/// The `q`-quantile (0..1) of `values` (a subsample of at most ~256k values).
fn quantile(values: &[f32], q: f32) -> Option<f32> {
    let step = (values.len() / 262_144).max(1);
    let mut v: Vec<f32> = values
        .iter()
        .step_by(step)
        .copied()
        .filter(|x| x.is_finite())
        .collect();
    if v.is_empty() {
        return None;
    }
    let k = ((v.len() - 1) as f32 * q.clamp(0.0, 1.0)).round() as usize;
    let (_, x, _) = v.select_nth_unstable_by(k, f32::total_cmp);
    Some(*x)
}

/// Forward differences of `v` (row-major `w x h`) along x and along rows.
fn forward_differences(v: &[f32], w: usize, h: usize) -> (Vec<f32>, Vec<f32>) {
    let mut gx = vec![0.0f32; w * h];
    let mut gy = vec![0.0f32; w * h];
    gx.par_chunks_mut(w)
        .zip(gy.par_chunks_mut(w))
        .enumerate()
        .for_each(|(y, (rx, ry))| {
            for x in 0..w {
                let i = y * w + x;
                if x + 1 < w {
                    rx[x] = v[i + 1] - v[i];
                }
                if y + 1 < h {
                    ry[x] = v[i + w] - v[i];
                }
            }
        });
    (gx, gy)
}

/// `-div(W g)`-style operator: `D^T W D u` for forward differences `D`
/// (Neumann borders), written into `out`.
fn apply_weighted(
    u: &[f64],
    wx: &[f32],
    wy: &[f32],
    lambda: f64,
    w: usize,
    h: usize,
    out: &mut [f64],
) {
    out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, o) in row.iter_mut().enumerate() {
            let i = y * w + x;
            let mut v = lambda * u[i];
            if x + 1 < w {
                v += f64::from(wx[i]) * (u[i] - u[i + 1]);
            }
            if x > 0 {
                v += f64::from(wx[i - 1]) * (u[i] - u[i - 1]);
            }
            if y + 1 < h {
                v += f64::from(wy[i]) * (u[i] - u[i + w]);
            }
            if y > 0 {
                v += f64::from(wy[i - w]) * (u[i] - u[i - w]);
            }
            *o = v;
        }
    });
}

/// Target gradients and their least-squares weights (row-major, forward differences).
#[derive(Clone, Copy)]
struct Gradients<'a> {
    gx: &'a [f32],
    gy: &'a [f32],
    wx: &'a [f32],
    wy: &'a [f32],
}

/// Dot product summed over fixed chunks in order, so the result (and the
/// decomposition) is the same on every run whatever rayon's scheduling.
fn ordered_dot(a: &[f64], b: &[f64]) -> f64 {
    const CHUNK: usize = 4096;
    let partial: Vec<f64> = a
        .par_chunks(CHUNK)
        .zip(b.par_chunks(CHUNK))
        .map(|(x, y)| x.iter().zip(y).map(|(x, y)| x * y).sum::<f64>())
        .collect();
    partial.iter().sum()
}

/// Weighted, screened least-squares integration: the `u` minimising
/// `sum wx (dx u - gx)^2 + wy (dy u - gy)^2 + lambda (u - prior)^2`, by
/// conjugate gradients preconditioned with the exact uniform-weight solver
/// (DCT), from `init`, mean removed.
fn weighted_integrate(
    g: &Gradients<'_>,
    prior: &[f32],
    lambda: f64,
    init: Plane,
    iterations: usize,
) -> Plane {
    let (w, h) = (init.width, init.height);
    let n = w * h;
    if n <= 1 {
        return init;
    }
    let Gradients { gx, gy, wx, wy } = *g;
    // b = D^T W g.
    let mut b = vec![0.0f64; n];
    b.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, o) in row.iter_mut().enumerate() {
            let i = y * w + x;
            let mut v = lambda * f64::from(prior[i]);
            if x + 1 < w {
                v -= f64::from(wx[i] * gx[i]);
            }
            if x > 0 {
                v += f64::from(wx[i - 1] * gx[i - 1]);
            }
            if y + 1 < h {
                v -= f64::from(wy[i] * gy[i]);
            }
            if y > 0 {
                v += f64::from(wy[i - w] * gy[i - w]);
            }
            *o = v;
        }
    });
    let mut u: Vec<f64> = init.data.iter().map(|&v| f64::from(v)).collect();
    let mut au = vec![0.0f64; n];
    apply_weighted(&u, wx, wy, lambda, w, h, &mut au);
    let mut r: Vec<f64> = b.iter().zip(&au).map(|(b, a)| b - a).collect();
    let precondition = |r: &[f64]| -> Vec<f64> {
        // (D^T D)^-1 r: the Neumann solver solves lap(z) = f with lap = -D^T D.
        let z = crate::poisson::solve_poisson_neumann(r.iter().map(|v| -v).collect(), w, h);
        z.data.into_iter().map(f64::from).collect()
    };
    let mut z = precondition(&r);
    let mut p = z.clone();
    let mut rz = ordered_dot(&r, &z);
    let r0 = rz.abs();
    let mut ap = vec![0.0f64; n];
    for _ in 0..iterations {
        if rz.is_nan() || rz.abs() <= 1e-10 * r0 {
            break;
        }
        apply_weighted(&p, wx, wy, lambda, w, h, &mut ap);
        let pap = ordered_dot(&p, &ap);
        if pap.is_nan() || pap <= 0.0 {
            break;
        }
        let alpha = rz / pap;
        u.par_iter_mut().zip(&p).for_each(|(u, p)| *u += alpha * p);
        r.par_iter_mut().zip(&ap).for_each(|(r, a)| *r -= alpha * a);
        z = precondition(&r);
        let rz_new = ordered_dot(&r, &z);
        let beta = rz_new / rz;
        rz = rz_new;
        p.par_iter_mut()
            .zip(&z)
            .for_each(|(p, z)| *p = z + beta * *p);
    }
    let mean = u.iter().sum::<f64>() / n as f64;
    Plane {
        width: w,
        height: h,
        data: u.into_iter().map(|v| (v - mean) as f32).collect(),
    }
}

impl RetinexDecomposer {
    /// Soft albedo weight in \[0,1\] of a gradient: its chromaticity change `dc`
    /// (L1) and its step-ness `excess`, the amount by which `|d ln lum|`
    /// exceeds the mean of the gradients two pixels before and after it along
    /// the same direction (a smooth shading ramp, even a steep one near a
    /// silhouette, has none; a step, even blurred over two pixels, has most).
    fn albedo_weight(&self, dc: f32, excess: f32) -> f32 {
        smoothstep(self.chroma_low, self.chroma_high, dc).max(smoothstep(
            self.step_low,
            self.step_high,
            excess,
        ))
    }

    /// Replaces the raw gradients `g` (along x when `along_x`, else along rows)
    /// by their shading parts, given the chromaticity changes `dc` across them;
    /// returns the shading weights in \[0,1\] (1 - albedo weight).
    fn classify(&self, g: &mut [f32], dc: &[f32], w: usize, h: usize, along_x: bool) -> Vec<f32> {
        let raw = g.to_vec();
        let mut weight = vec![0.0f32; g.len()];
        g.par_chunks_mut(w)
            .zip(weight.par_chunks_mut(w))
            .enumerate()
            .for_each(|(y, (row, wrow))| {
                for (x, (out, wt)) in row.iter_mut().zip(wrow.iter_mut()).enumerate() {
                    let i = y * w + x;
                    let (pos, len) = if along_x { (x, w - 1) } else { (y, h - 1) };
                    if pos >= len {
                        *out = 0.0;
                        continue;
                    }
                    let stride = if along_x { 1 } else { w };
                    let mut sum = 0.0f32;
                    let mut k = 0.0f32;
                    if pos >= 2 {
                        sum += raw[i - 2 * stride].abs();
                        k += 1.0;
                    }
                    if pos + 2 < len {
                        sum += raw[i + 2 * stride].abs();
                        k += 1.0;
                    }
                    let around = if k > 0.0 { sum / k } else { 0.0 };
                    let excess = raw[i].abs() - around;
                    let keep = 1.0 - self.albedo_weight(dc[i], excess);
                    *out = raw[i] * keep;
                    *wt = keep;
                }
            });
        weight
    }

    /// Log luminance and the classified gradients `(gx, gy, wx, wy)` (shading
    /// parts and least-squares weights) of a sanitised, non-empty image.
    fn gradients(&self, image: &Rgb) -> (Vec<f32>, [Vec<f32>; 4]) {
        let (w, h) = (image.width, image.height);
        let n = w * h;
        let lum: Vec<f64> = image
            .data
            .par_iter()
            .map(|&p| f64::from(crate::color::luminance(p)))
            .collect();
        let mean_lum = ordered_dot(&lum, &vec![1.0; n]) / n.max(1) as f64;
        let eps = (1e-3 * mean_lum as f32).max(1e-9);
        let log_lum: Vec<f32> = image
            .data
            .par_iter()
            .map(|&p| (crate::color::luminance(p) + eps).ln())
            .collect();
        let chroma: Vec<[f32; 3]> = image
            .data
            .par_iter()
            .map(|&p| {
                let s = p[0] + p[1] + p[2] + 3.0 * eps;
                [p[0] / s, p[1] / s, p[2] / s]
            })
            .collect();
        let l1 = |a: [f32; 3], b: [f32; 3]| {
            (a[0] - b[0]).abs() + (a[1] - b[1]).abs() + (a[2] - b[2]).abs()
        };
        let mut dcx = vec![0.0f32; n];
        let mut dcy = vec![0.0f32; n];
        dcx.par_chunks_mut(w)
            .zip(dcy.par_chunks_mut(w))
            .enumerate()
            .for_each(|(y, (rx, ry))| {
                for x in 0..w {
                    let i = y * w + x;
                    if x + 1 < w {
                        rx[x] = l1(chroma[i], chroma[i + 1]);
                    }
                    if y + 1 < h {
                        ry[x] = l1(chroma[i], chroma[i + w]);
                    }
                }
            });
        let (mut gx, mut gy) = forward_differences(&log_lum, w, h);
        let wx = self.classify(&mut gx, &dcx, w, h, true);
        let wy = self.classify(&mut gy, &dcy, w, h, false);
        (log_lum, [gx, gy, wx, wy])
    }

    /// Log shading (mean zero, before scaling) of a sanitised image.
    #[must_use]
    pub fn log_shading(&self, image: &Rgb) -> Plane {
        let (w, h) = (image.width, image.height);
        if w * h == 0 {
            return Plane::filled(w, h, 0.0);
        }
        let (log_lum, [gx, gy, _, _]) = self.gradients(image);
        let plane = |data: Vec<f32>, w, h| Image {
            width: w,
            height: h,
            data,
        };
        let fine = crate::poisson::integrate_gradients(&plane(gx, w, h), &plane(gy, w, h));
        if self.iterations == 0 || w * h <= 1 {
            return fine;
        }
        // Global structure on the coarse grid.
        let (cw, ch) = crate::resample::fit_within(w, h, self.coarse_side.max(8));
        let small = crate::resample::resize_rgb(image, cw, ch);
        let (small_log, [cgx, cgy, cwx, cwy]) = self.gradients(&small);
        let fine_small = crate::resample::resize_plane(&fine, cw, ch);
        let lambda = if self.gray_world_scale > 0.0 {
            let l = f64::from(self.gray_world_scale) * cw.min(ch) as f64;
            1.0 / (l * l)
        } else {
            0.0
        };
        let cut = self.cut_weight.max(1e-6);
        let cwx: Vec<f32> = cwx.iter().map(|&k| k.max(cut)).collect();
        let cwy: Vec<f32> = cwy.iter().map(|&k| k.max(cut)).collect();
        let coarse = weighted_integrate(
            &Gradients {
                gx: &cgx,
                gy: &cgy,
                wx: &cwx,
                wy: &cwy,
            },
            &small_log,
            lambda,
            fine_small.clone(),
            self.iterations,
        );
        if (cw, ch) == (w, h) {
            return coarse;
        }
        // Upsample the correction; a guided filter snaps its steps to the image's edges.
        let correction = coarse.zip_map(&fine_small, |c, f| c - f);
        let up = crate::resample::resize_plane(&correction, w, h);
        let factor = (w as f32 / cw as f32).max(h as f32 / ch as f32);
        let r = (2.0 * factor).ceil() as usize;
        let guide = plane(log_lum, w, h);
        let up = filter::guided_filter(&guide, &up, r, 1e-3);
        fine.zip_map(&up, |f, c| f + c)
    }
}

impl IntrinsicEstimator for RetinexDecomposer {
    fn name(&self) -> &str {
        "classical color Retinex"
    }

    fn decompose(&self, image: &Rgb) -> Result<Intrinsic> {
        let clean = image.map(sanitize);
        let log_s = self.log_shading(&clean);
        let raw = log_s.map(|v| v.clamp(-60.0, 60.0).exp());
        // Scale: a high percentile of albedo max-channel maps to `albedo_target`.
        let ratio: Vec<f32> = clean
            .data
            .par_iter()
            .zip(raw.data.par_iter())
            .filter(|(p, _)| p[0].max(p[1]).max(p[2]) > 0.0)
            .map(|(p, &s)| p[0].max(p[1]).max(p[2]) / s)
            .collect();
        let scale = quantile(&ratio, self.albedo_percentile)
            .filter(|v| v.is_finite() && *v > 0.0)
            .map_or(1.0, |p| p / self.albedo_target.clamp(1e-3, 1.0));
        let shading = clean.zip_map(&raw, |p, s| {
            let s = s * scale;
            let s = if s.is_finite() { s } else { f32::MAX };
            s.max(p[0].max(p[1]).max(p[2])).max(MIN_SHADING)
        });
        let albedo = clean.zip_map(&shading, |p, s| p.map(|v| (v / s).clamp(0.0, 1.0)));
        Ok(Intrinsic::grey(albedo, shading))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{scene, SceneKind};
    use glam::Vec3;

    #[test]
    fn decomposition_is_repeatable_bit_for_bit() {
        let s = scene(SceneKind::Blob, 320, 240, Vec3::new(0.5, 0.6, 0.7), 0.2, 9);
        let d = RetinexDecomposer::default();
        let a = d.decompose(&s.image).unwrap();
        for _ in 0..3 {
            let b = d.decompose(&s.image).unwrap();
            assert!(a.shading.data == b.shading.data && a.albedo.data == b.albedo.data);
        }
    }

    fn check_invariants(image: &Rgb, d: &Intrinsic) {
        assert_eq!(
            (d.albedo.width, d.albedo.height),
            (image.width, image.height)
        );
        assert_eq!(
            (d.shading.width, d.shading.height),
            (image.width, image.height)
        );
        for i in 0..image.len() {
            let (p, a, s) = (image.data[i], d.albedo.data[i], d.shading.data[i]);
            assert!(s.is_finite() && s >= MIN_SHADING, "shading {s}");
            for c in 0..3 {
                assert!((0.0..=1.0).contains(&a[c]), "albedo {a:?}");
                let v = if p[c].is_finite() { p[c].max(0.0) } else { 0.0 };
                assert!(
                    (a[c] * s - v).abs() <= 1e-6 * v.max(1e-3),
                    "A*S {} != I {v}",
                    a[c] * s
                );
            }
        }
    }

    #[test]
    fn reconstructs_the_image_exactly() {
        // 300x200 takes the coarse-grid path (long side > 256).
        for (w, h) in [(80, 60), (300, 200)] {
            let s = scene(SceneKind::Box, w, h, Vec3::new(0.6, 0.7, 0.8), 0.1, 4);
            let d = RetinexDecomposer::default().decompose(&s.image).unwrap();
            check_invariants(&s.image, &d);
        }
    }

    #[test]
    fn degenerate_inputs() {
        let r = RetinexDecomposer::default();
        let cases = [
            Rgb::filled(0, 0, [0.0; 3]),
            Rgb::filled(1, 1, [0.3, 0.2, 0.1]),
            Rgb::filled(1, 1, [0.0; 3]),
            Rgb::filled(7, 1, [0.5; 3]),
            Rgb::filled(1, 9, [0.5; 3]),
            Rgb::filled(16, 12, [0.0; 3]),
            Rgb::filled(16, 12, [0.2, 0.4, 0.6]),
            Rgb::filled(16, 12, [40.0, 50.0, 60.0]),
        ];
        for img in &cases {
            let d = r.decompose(img).unwrap();
            check_invariants(img, &d);
        }
        // Constant input: constant shading and albedo.
        let d = r.decompose(&cases[6]).unwrap();
        let (lo, hi) = d.shading.min_max();
        assert!((hi - lo) <= 1e-5 * hi);
        // HDR and half-black image, and NaN / negative values: no NaN out.
        let mut img = Rgb::filled(20, 10, [5.0, 2.0, 8.0]);
        for x in 0..10 {
            for y in 0..10 {
                img.set(x, y, [0.0; 3]);
            }
        }
        img.set(15, 5, [f32::NAN, -1.0, f32::INFINITY]);
        let d = r.decompose(&img).unwrap();
        check_invariants(&img, &d);
    }

    #[test]
    fn separates_a_colour_patch_from_a_shading_ramp() {
        // Shading: a horizontal ramp; albedo: a red square on grey.
        let (w, h) = (64, 48);
        let mut img = Rgb::filled(w, h, [0.0; 3]);
        let mut truth = Plane::filled(w, h, 0.0);
        for y in 0..h {
            for x in 0..w {
                let s = 0.3 + x as f32 / w as f32;
                let a = if (20..40).contains(&x) && (15..35).contains(&y) {
                    [0.8, 0.2, 0.1]
                } else {
                    [0.5, 0.5, 0.5]
                };
                img.set(x, y, a.map(|v| v * s));
                truth.set(x, y, s);
            }
        }
        let d = RetinexDecomposer::default().decompose(&img).unwrap();
        check_invariants(&img, &d);
        // Shading is (up to scale) the ramp around the patch and inside it; the
        // patch's own level is set partly by the grey-world term (a red patch
        // is darker than grey, so its shading comes out somewhat lower).
        let ratio = |x, y| d.shading.get(x, y) / truth.get(x, y);
        let r0 = ratio(30, 5);
        for (x, y) in [(10, 25), (50, 25), (5, 40), (60, 2)] {
            let r = ratio(x, y) / r0;
            assert!((r - 1.0).abs() < 0.08, "outside {x},{y}: {r}");
        }
        let r1 = ratio(22, 25);
        for (x, y) in [(30, 25), (37, 25), (25, 17), (35, 32)] {
            let r = ratio(x, y) / r1;
            assert!((r - 1.0).abs() < 0.08, "inside {x},{y}: {r}");
        }
        assert!((0.55..1.1).contains(&(r1 / r0)), "patch level {}", r1 / r0);
        // Albedo inside the patch is red.
        let a = d.albedo.get(30, 25);
        assert!(a[0] > 2.0 * a[1]);
    }

    /// `cargo test --release --lib intrinsic::tests::timing -- --ignored --nocapture`
    #[test]
    #[ignore = "timing; run in release"]
    fn timing_1mp() {
        let s = scene(SceneKind::Blob, 1216, 832, Vec3::new(0.5, 0.5, 0.7), 0.2, 5);
        let r = RetinexDecomposer::default();
        let _ = r.decompose(&s.image).unwrap();
        let t = std::time::Instant::now();
        for _ in 0..3 {
            let _ = r.decompose(&s.image).unwrap();
        }
        eprintln!(
            "decompose {}x{}: {:.1} ms, {} threads",
            s.image.width,
            s.image.height,
            t.elapsed().as_secs_f64() * 1000.0 / 3.0,
            rayon::current_num_threads()
        );
    }
}
