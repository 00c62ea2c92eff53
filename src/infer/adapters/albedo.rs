//! The `albedo` slot (albedo harmonizer): a network that predicts the
//! parameters of the object's albedo edit (paper section 3.1).
//!
//! Input `[1, 4, H, W]`: the composite's albedo, linear RGB in \[0,1\], and
//! the soft object mask in \[0,1\], at the slot's working size (256 by
//! default), padded to a multiple of 32. Output `[1, 6]` (or `[6]`):
//! `[exposure (stops), wb_r, wb_g, wb_b, saturation, curve]` as in
//! [`AlbedoEdit`]: white-balance gains (renormalised to unit luminance),
//! saturation multiplier, tone-curve exponent. Values are clamped to
//! exposure ±4 stops and the multipliers to [1/4, 4]. The tone curve's
//! pivot is the object's geometric-mean albedo luminance, as for the
//! built-in. `strength` (`--albedo-strength`) moves the edit that fraction
//! of the way from the identity (exposure scaled, multipliers raised to
//! `strength`), exactly as for the built-in, so `1` applies the network's edit fully.

use super::Runner;
use crate::buffer::{Plane, Rgb};
use crate::color::luminance;
use crate::error::Result;
use crate::harmonize::AlbedoEdit;
use crate::harmonize::AlbedoHarmonizer;
use crate::resample::{resize_plane, resize_rgb};

use super::super::slots;
use super::super::tiling::{round_up, Planar};

/// Number of edit parameters the model outputs.
pub const PARAMS: usize = 6;

/// An albedo-harmonization network in the `albedo` slot.
#[derive(Clone, Debug)]
pub struct OnnxHarmonizer {
    runner: Runner,
    name: String,
}

/// The geometric-mean luminance of `albedo` weighted by `mask` (0.5 when empty).
fn pivot(albedo: &Rgb, mask: &Plane) -> f32 {
    let (mut s, mut w) = (0.0f64, 0.0f64);
    for (p, &m) in albedo.data.iter().zip(&mask.data) {
        if m > 0.0 {
            s += f64::from(m) * f64::from(luminance(*p).max(1e-4)).ln();
            w += f64::from(m);
        }
    }
    if w > 0.0 {
        ((s / w).exp() as f32).max(1e-3)
    } else {
        0.5
    }
}

/// The edit from the six raw parameters, clamped and moved `strength` of the way.
#[must_use]
pub fn edit_from_params(p: [f32; PARAMS], strength: f32, pivot: f32) -> AlbedoEdit {
    let k = strength.clamp(0.0, 1.0);
    let mult = |v: f32| v.clamp(0.25, 4.0).powf(k);
    let mut wb = [mult(p[1]), mult(p[2]), mult(p[3])];
    let l = luminance(wb).max(1e-6);
    wb = wb.map(|g| g / l);
    AlbedoEdit {
        white_balance: wb,
        curve: mult(p[5]),
        exposure: p[0].clamp(-4.0, 4.0) * k,
        saturation: mult(p[4]),
        pivot,
    }
}

impl OnnxHarmonizer {
    /// Wraps a runner bound to the `albedo` slot.
    #[must_use]
    pub fn new(runner: Runner) -> Self {
        let name = format!("onnx {}", runner.model.source().display());
        Self { runner, name }
    }
}

impl AlbedoHarmonizer for OnnxHarmonizer {
    fn name(&self) -> &str {
        &self.name
    }

    fn estimate(&self, albedo: &Rgb, mask: &Plane, strength: f32) -> Result<AlbedoEdit> {
        let (w, h) = self.runner.working_size(albedo.width, albedo.height);
        let a = resize_rgb(albedo, w, h);
        let m = resize_plane(mask, w, h);
        let mut planes: Vec<Plane> = (0..3).map(|c| a.map(|p| p[c].clamp(0.0, 1.0))).collect();
        planes.push(m.map(|v| v.clamp(0.0, 1.0)));
        let t = Planar::from_planes(&planes);
        let t = match slots::fixed_size(&self.runner.model) {
            Some((fh, fw)) => t.resize(fw, fh),
            None => t.pad_edges(
                round_up(w, self.runner.multiple),
                round_up(h, self.runner.multiple),
            ),
        };
        let (_, out) = self.runner.model.run(&t.data, &[1, 4, t.height, t.width])?;
        if out.len() != PARAMS {
            return Err(self.runner.error(format!(
                "returned {} values; the albedo contract expects 6 (exposure, wb r, wb g, wb b, saturation, curve)",
                out.len()
            )));
        }
        if !out.iter().all(|v| v.is_finite()) {
            return Err(self
                .runner
                .error("produced NaN or infinite edit parameters".into()));
        }
        let mut p = [0.0f32; PARAMS];
        p.copy_from_slice(&out);
        Ok(edit_from_params(p, strength, pivot(albedo, mask)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn params_map_to_the_edit() {
        let e = edit_from_params([0.5, 1.1, 1.0, 0.9, 1.2, 1.0], 1.0, 0.3);
        assert!((e.exposure - 0.5).abs() < 1e-6);
        assert!((luminance(e.white_balance) - 1.0).abs() < 1e-5);
        assert!(e.white_balance[0] > e.white_balance[2]);
        assert!((e.saturation - 1.2).abs() < 1e-6);
        assert_eq!(e.pivot, 0.3);
        let none = edit_from_params([3.0, 2.0, 1.0, 0.5, 3.0, 2.0], 0.0, 0.3);
        assert_eq!(none.exposure, 0.0);
        assert_eq!(none.saturation, 1.0);
        let clamped = edit_from_params([99.0, 1.0, 1.0, 1.0, 99.0, 0.0], 1.0, 0.3);
        assert_eq!(clamped.exposure, 4.0);
        assert_eq!(clamped.saturation, 4.0);
        assert_eq!(clamped.curve, 0.25);
    }
}
