//! Intrinsic decomposition `I = A * S` (albedo RGB in [0,1], grey shading >= 0).
//!
//! The built-in method is a classical colour Retinex (Land and McCann 1971;
//! Funt, Drew and Brockington 1992; the chromaticity classifier of Tappen,
//! Freeman and Adelson 2005 in its simplest form): shading is grey and smooth,
//! albedo is piecewise constant, so a log-luminance gradient across which the
//! chromaticity changes, or which is a large step, belongs to albedo and every
//! other gradient to shading. The shading-classified gradients are integrated
//! exactly in the least-squares sense ([`crate::poisson`]), smoothed edge-aware,
//! and albedo follows as `image / shading`.

use rayon::prelude::*;

use crate::buffer::{Image, Plane, Rgb};
use crate::error::Result;
use crate::filter;

/// Albedo and shading of an image, with `albedo * shading == image` per pixel.
#[derive(Clone, Debug)]
pub struct Intrinsic {
    pub albedo: Rgb,
    pub shading: Plane,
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
/// constant and shading that varies smoothly. A gradient is called albedo with
/// weight `max(smoothstep(chroma), smoothstep(|d log lum|))`; the remaining
/// part is integrated to log shading, then smoothed by a self-guided filter
/// (keeps strong shading edges such as shadow borders, removes small leftover
/// texture). Albedo scale rule: shading is scaled so that the
/// [`albedo_percentile`](Self::albedo_percentile) of the albedo's largest
/// channel equals [`albedo_target`](Self::albedo_target); then shading is
/// raised to the pixel's largest channel wherever that is needed to keep
/// albedo <= 1. Fails (by design) on smooth albedo gradients (taken as
/// shading), on grey-level albedo edges below the luminance threshold, on
/// coloured light, and on shading discontinuities that coincide with colour
/// edges (occlusion boundaries: the shading is made continuous there).
#[derive(Clone, Debug)]
pub struct RetinexDecomposer {
    /// L1 change of chromaticity `rgb / (r+g+b)` where a gradient starts to count as albedo.
    pub chroma_low: f32,
    /// L1 chromaticity change where a gradient is fully albedo.
    pub chroma_high: f32,
    /// `|d ln(luminance)|` per pixel where a gradient starts to count as albedo.
    pub step_low: f32,
    /// `|d ln(luminance)|` per pixel where a gradient is fully albedo.
    pub step_high: f32,
    /// Radius of the self-guided smoothing of log shading, as a fraction of the
    /// short image side (0 turns the smoothing off).
    pub smooth_radius: f32,
    /// Guided-filter `eps` in (log shading)^2: edges of larger contrast are kept.
    pub smooth_eps: f32,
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
            step_low: 0.2,
            step_high: 0.5,
            smooth_radius: 0.01,
            smooth_eps: 0.01,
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

impl RetinexDecomposer {
    /// Soft albedo weight in [0,1] of the gradient between pixels `a` and `b`
    /// (log luminances `la`, `lb`, chromaticities `ca`, `cb`).
    fn albedo_weight(&self, la: f32, lb: f32, ca: [f32; 3], cb: [f32; 3]) -> f32 {
        let dc = (ca[0] - cb[0]).abs() + (ca[1] - cb[1]).abs() + (ca[2] - cb[2]).abs();
        smoothstep(self.chroma_low, self.chroma_high, dc).max(smoothstep(
            self.step_low,
            self.step_high,
            (lb - la).abs(),
        ))
    }

    /// Log shading (mean zero, before scaling) of a sanitised image.
    #[must_use]
    pub fn log_shading(&self, image: &Rgb) -> Plane {
        let (w, h) = (image.width, image.height);
        let n = w * h;
        if n == 0 {
            return Plane::filled(w, h, 0.0);
        }
        let mean_lum = image
            .data
            .par_iter()
            .map(|&p| f64::from(crate::color::luminance(p)))
            .sum::<f64>()
            / n.max(1) as f64;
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
        let mut gx = vec![0.0f32; n];
        let mut gy = vec![0.0f32; n];
        gx.par_chunks_mut(w.max(1))
            .zip(gy.par_chunks_mut(w.max(1)))
            .enumerate()
            .for_each(|(y, (rx, ry))| {
                for x in 0..w {
                    let i = y * w + x;
                    if x + 1 < w {
                        let wa = self.albedo_weight(
                            log_lum[i],
                            log_lum[i + 1],
                            chroma[i],
                            chroma[i + 1],
                        );
                        rx[x] = (log_lum[i + 1] - log_lum[i]) * (1.0 - wa);
                    }
                    if y + 1 < h {
                        let j = i + w;
                        let wa = self.albedo_weight(log_lum[i], log_lum[j], chroma[i], chroma[j]);
                        ry[x] = (log_lum[j] - log_lum[i]) * (1.0 - wa);
                    }
                }
            });
        let gx = Image {
            width: w,
            height: h,
            data: gx,
        };
        let gy = Image {
            width: w,
            height: h,
            data: gy,
        };
        let s = crate::poisson::integrate_gradients(&gx, &gy);
        let r = (self.smooth_radius * w.min(h) as f32).round() as usize;
        if r >= 1 && self.smooth_eps > 0.0 {
            filter::guided_filter(&s, &s, r, self.smooth_eps)
        } else {
            s
        }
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
        Ok(Intrinsic { albedo, shading })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{scene, SceneKind};
    use glam::Vec3;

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
        let s = scene(SceneKind::Box, 80, 60, Vec3::new(0.6, 0.7, 0.8), 0.1, 4);
        let d = RetinexDecomposer::default().decompose(&s.image).unwrap();
        check_invariants(&s.image, &d);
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
        // Shading is (up to scale) the ramp: same ratio inside and outside the patch.
        let ratio = |x, y| d.shading.get(x, y) / truth.get(x, y);
        let r0 = ratio(30, 5);
        for (x, y) in [(30, 25), (10, 25), (50, 25), (25, 20)] {
            assert!(
                (ratio(x, y) / r0 - 1.0).abs() < 0.08,
                "{x},{y}: {}",
                ratio(x, y) / r0
            );
        }
        // Albedo inside the patch is red.
        let a = d.albedo.get(30, 25);
        assert!(a[0] > 2.0 * a[1]);
    }
}
