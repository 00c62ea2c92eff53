//! Smoothing filters shared by the estimators: box and Gaussian-like blurs, a
//! masked (normalised) blur, and He et al.'s guided filter (edge-aware).

use rayon::prelude::*;

use crate::buffer::Plane;

/// Box mean over a `(2r+1)^2` window, borders handled by shrinking the window.
#[must_use]
pub fn box_blur(p: &Plane, r: usize) -> Plane {
    if r == 0 {
        return p.clone();
    }
    let (w, h) = (p.width, p.height);
    // Horizontal pass per row with a running sum.
    let mut tmp = vec![0.0f32; w * h];
    tmp.par_chunks_mut(w)
        .zip(p.data.par_chunks(w))
        .for_each(|(dst, src)| box_1d(src, dst, r));
    // Vertical pass: transpose-free, per column block.
    let mut out = vec![0.0f32; w * h];
    let cols: Vec<Vec<f32>> = (0..w)
        .into_par_iter()
        .map(|x| {
            let col: Vec<f32> = (0..h).map(|y| tmp[y * w + x]).collect();
            let mut res = vec![0.0; h];
            box_1d(&col, &mut res, r);
            res
        })
        .collect();
    for (x, col) in cols.iter().enumerate() {
        for (y, &v) in col.iter().enumerate() {
            out[y * w + x] = v;
        }
    }
    Plane {
        width: w,
        height: h,
        data: out,
    }
}

fn box_1d(src: &[f32], dst: &mut [f32], r: usize) {
    let n = src.len();
    let mut prefix = Vec::with_capacity(n + 1);
    prefix.push(0.0f64);
    let mut s = 0.0f64;
    for &v in src {
        s += f64::from(v);
        prefix.push(s);
    }
    for (i, d) in dst.iter_mut().enumerate() {
        let lo = i.saturating_sub(r);
        let hi = (i + r + 1).min(n);
        *d = ((prefix[hi] - prefix[lo]) / (hi - lo) as f64) as f32;
    }
}

/// Approximate Gaussian blur of standard deviation `sigma` (three box passes).
#[must_use]
pub fn gaussian_blur(p: &Plane, sigma: f32) -> Plane {
    if sigma < 0.5 {
        return p.clone();
    }
    // Three boxes of radius r have variance 3 * ((2r+1)^2 - 1) / 12.
    let r = ((((4.0 * sigma * sigma + 1.0).sqrt() - 1.0) / 2.0).round() as usize).max(1);
    box_blur(&box_blur(&box_blur(p, r), r), r)
}

/// Blur of `p` weighted by `w` (normalised convolution): the mean of `p` over
/// nearby pixels where `w > 0`. Pixels with no weight nearby get `fallback`.
#[must_use]
pub fn masked_blur(p: &Plane, w: &Plane, sigma: f32, fallback: f32) -> Plane {
    let pw = p.zip_map(w, |a, b| a * b);
    let num = gaussian_blur(&pw, sigma);
    let den = gaussian_blur(w, sigma);
    num.zip_map(&den, |n, d| if d > 1e-6 { n / d } else { fallback })
}

/// Linear coefficients `(a, b)` of He et al.'s guided filter, so that the
/// filtered output is `mean(a) * guide + mean(b)`: edge-aware smoothing of
/// `src` that follows the edges of `guide`. `eps` sets how strong an edge of
/// `guide` must be to be kept (in `guide`'s units squared).
#[must_use]
pub fn guided_coefficients(guide: &Plane, src: &Plane, r: usize, eps: f32) -> (Plane, Plane) {
    let mean_i = box_blur(guide, r);
    let mean_p = box_blur(src, r);
    let ip = box_blur(&guide.zip_map(src, |a, b| a * b), r);
    let ii = box_blur(&guide.map(|a| a * a), r);
    let mut a = Plane::filled(guide.width, guide.height, 0.0);
    let mut b = Plane::filled(guide.width, guide.height, 0.0);
    a.data
        .par_iter_mut()
        .zip(b.data.par_iter_mut())
        .enumerate()
        .for_each(|(i, (a, b))| {
            let var = ii.data[i] - mean_i.data[i] * mean_i.data[i];
            let cov = ip.data[i] - mean_i.data[i] * mean_p.data[i];
            *a = cov / (var.max(0.0) + eps);
            *b = mean_p.data[i] - *a * mean_i.data[i];
        });
    (box_blur(&a, r), box_blur(&b, r))
}

/// He et al.'s guided filter of `src` with `guide`.
#[must_use]
pub fn guided_filter(guide: &Plane, src: &Plane, r: usize, eps: f32) -> Plane {
    let (a, b) = guided_coefficients(guide, src, r, eps);
    let mut out = a.zip_map(guide, |a, g| a * g);
    out.data
        .par_iter_mut()
        .zip(&b.data)
        .for_each(|(o, &b)| *o += b);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_blur_preserves_mean_of_constant_and_smooths_step() {
        let p = Plane::filled(9, 7, 2.0);
        assert!(box_blur(&p, 3).data.iter().all(|&v| (v - 2.0).abs() < 1e-6));
        let step = Plane::from_vec(6, 1, vec![0.0, 0.0, 0.0, 1.0, 1.0, 1.0]).unwrap();
        let b = box_blur(&step, 1);
        assert!((b.get(2, 0) - 1.0 / 3.0).abs() < 1e-6);
        assert!((b.get(3, 0) - 2.0 / 3.0).abs() < 1e-6);
    }

    #[test]
    fn guided_filter_keeps_guide_edges() {
        // A step in the guide and the source: the guided filter keeps it sharp.
        let data: Vec<f32> = (0..40 * 10)
            .map(|i| if i % 40 < 20 { 0.0 } else { 1.0 })
            .collect();
        let g = Plane::from_vec(40, 10, data).unwrap();
        let out = guided_filter(&g, &g, 4, 1e-4);
        assert!(out.get(18, 5) < 0.05 && out.get(21, 5) > 0.95);
        let blurred = box_blur(&g, 4);
        assert!(blurred.get(18, 5) > 0.2);
    }

    #[test]
    fn masked_blur_ignores_unweighted() {
        let p = Plane::from_vec(4, 1, vec![1.0, 1.0, 100.0, 100.0]).unwrap();
        let w = Plane::from_vec(4, 1, vec![1.0, 1.0, 0.0, 0.0]).unwrap();
        let b = masked_blur(&p, &w, 2.0, 0.0);
        assert!(b.data.iter().all(|&v| (v - 1.0).abs() < 1e-5));
    }
}
