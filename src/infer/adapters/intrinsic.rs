//! The `intrinsic` slot: a network that splits RGB into albedo and shading.
//!
//! Input `[1, 3, H, W]` RGB in \[0,1\] (`input = "srgb"` by default or
//! `"linear"`; optional ImageNet `normalize`). Output, chosen by its channel count:
//!
//! - `[1, 1, H, W]`: grey **inverse shading** `x = 1/(1+S)` in (0,1], the
//!   encoding of Careaga and Aksoy's intrinsic networks (the paper's
//!   checkpoints converted to ONNX); `S = 1/x - 1`;
//! - `[1, 3, H, W]`: linear albedo in \[0,1\]; the shading is then
//!   `luminance(I) / luminance(A)`;
//! - `[1, 4, H, W]`: **RGB shading** (the built-in network,
//!   `training/intrinsic_train.py`): channel 0 the inverse shading
//!   luminance `1/(1+L)`, channels 1-3 the shading's colour, linear RGB of
//!   unit luminance; RGB shading = `L * colour`, so a coloured light's
//!   colour lands in the shading and the albedo keeps the surface's own.
//!
//! Whichever it is, the result obeys the pipeline's invariant
//! `albedo * shading == image` exactly: the shading (upsampled from the
//! working size) is raised where needed so albedo stays <= 1, and albedo is
//! `image / shading` at the pipeline's resolution.

use super::{encode_rgb, Runner};
use crate::buffer::{Image, Plane, Rgb};
use crate::color::luminance;
use crate::error::Result;
use crate::infer::config::{InputEncoding, Normalization, SlotConfig};
use crate::intrinsic::{Intrinsic, IntrinsicEstimator, MIN_SHADING};
use crate::resample::{resize_plane, resize_rgb};
use crate::reshade::decode_inverse_shading;

/// An intrinsic-decomposition network in the `intrinsic` slot.
#[derive(Clone, Debug)]
pub struct OnnxIntrinsic {
    runner: Runner,
    encoding: InputEncoding,
    normalize: Normalization,
    name: String,
}

/// Albedo and grey shading from `image` and a shading estimate of its
/// size, with `albedo * shading == image` and albedo in \[0,1\].
#[must_use]
pub fn split_with_shading(image: &Rgb, shading: &Plane) -> Intrinsic {
    let s = image.zip_map(shading, |p, s| {
        let m = p[0].max(p[1]).max(p[2]);
        if s.is_finite() {
            s.max(m).max(MIN_SHADING)
        } else {
            m.max(MIN_SHADING)
        }
    });
    let albedo = image.zip_map(&s, |p, s| p.map(|v| (v.max(0.0) / s).min(1.0)));
    Intrinsic::grey(albedo, s)
}

/// Albedo and RGB shading from `image`, a shading luminance estimate and a
/// shading colour of its size, with `albedo * shading * tint == image` and
/// albedo in \[0,1\]: each channel of the RGB shading is raised where the
/// image is brighter (so albedo stays <= 1), then split again into its
/// luminance and a colour of unit luminance. The colour's channels are
/// bounded like a fitted light's ([`crate::light::MAX_COLOR_GAIN`]);
/// a non-finite estimate counts as white.
#[must_use]
pub fn split_with_rgb_shading(image: &Rgb, shading: &Plane, tint: &Rgb) -> Intrinsic {
    let g = crate::light::MAX_COLOR_GAIN;
    let rgb = image.zip_map(&shading.zip_map(tint, |s, t| (s, t)), |p, (s, t)| {
        let t = if t.iter().all(|v| v.is_finite() && *v > 0.0) {
            t.map(|v| v.clamp(1.0 / g, g))
        } else {
            [1.0; 3]
        };
        let s = if s.is_finite() { s.max(0.0) } else { 0.0 };
        [0, 1, 2].map(|k| (s * t[k]).max(p[k]).max(MIN_SHADING))
    });
    let lum = rgb.map(|s| luminance(s).max(MIN_SHADING));
    let albedo = image.zip_map(&rgb, |p, s| {
        [0, 1, 2].map(|k| (p[k].max(0.0) / s[k]).min(1.0))
    });
    let tint = rgb.zip_map(&lum, |s, l| s.map(|v| v / l));
    Intrinsic {
        albedo,
        shading: lum,
        tint: Some(tint),
    }
}

impl OnnxIntrinsic {
    /// Wraps a runner bound to the `intrinsic` slot, with the slot's options.
    #[must_use]
    pub fn new(runner: Runner, cfg: &SlotConfig) -> Self {
        let name = format!("onnx {}", runner.model.source().display());
        Self {
            runner,
            encoding: cfg.input.unwrap_or_default(),
            normalize: cfg.normalize.unwrap_or_default(),
            name,
        }
    }
}

impl IntrinsicEstimator for OnnxIntrinsic {
    fn name(&self) -> &str {
        &self.name
    }

    fn decompose(&self, image: &Rgb) -> Result<Intrinsic> {
        let t = encode_rgb(image, self.encoding, self.normalize);
        let out = self.runner.run_working(&t)?;
        let (w, h) = (image.width, image.height);
        if out.channels >= 4 {
            let n = out.width * out.height;
            let lum = out.plane(0).map(decode_inverse_shading);
            let tint_small: Rgb = Image {
                width: out.width,
                height: out.height,
                data: (0..n)
                    .map(|i| [out.channel(1)[i], out.channel(2)[i], out.channel(3)[i]])
                    .collect(),
            };
            return Ok(split_with_rgb_shading(
                image,
                &resize_plane(&lum, w, h),
                &resize_rgb(&tint_small, w, h),
            ));
        }
        let shading = if out.channels >= 3 {
            let n = out.width * out.height;
            let albedo_small: Rgb = Image {
                width: out.width,
                height: out.height,
                data: (0..n)
                    .map(|i| [out.channel(0)[i], out.channel(1)[i], out.channel(2)[i]])
                    .collect(),
            };
            let albedo = resize_rgb(&albedo_small, w, h);
            image.zip_map(&albedo, |p, a| {
                luminance(p).max(0.0) / luminance(a).max(1e-4)
            })
        } else {
            let s = out.plane(0).map(decode_inverse_shading);
            resize_plane(&s, w, h)
        };
        Ok(split_with_shading(image, &shading))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_keeps_the_product_and_bounds() {
        let image = Rgb::from_vec(3, 1, vec![[0.2, 0.4, 0.1], [0.9, 0.8, 0.7], [0.0; 3]]).unwrap();
        let shading = Plane::from_vec(3, 1, vec![0.5, 0.5, f32::NAN]).unwrap();
        let r = split_with_shading(&image, &shading);
        for i in 0..3 {
            for c in 0..3 {
                let a = r.albedo.data[i][c];
                assert!((0.0..=1.0).contains(&a));
                assert!((a * r.shading.data[i] - image.data[i][c]).abs() < 1e-6);
            }
        }
        assert_eq!(r.shading.data[0], 0.5);
        // Raised so the brightest channel's albedo is 1.
        assert!((r.shading.data[1] - 0.9).abs() < 1e-6);
        assert!(r.tint.is_none());
    }

    #[test]
    fn rgb_split_keeps_the_product_puts_colour_in_the_shading_and_bounds() {
        // A grey surface (albedo 0.5) under a warm light: the colour is the light's.
        let warm = [1.3, 0.95, 0.6];
        let lw = luminance(warm);
        let unit = warm.map(|v| v / lw);
        let image = Rgb::from_vec(
            4,
            1,
            vec![
                unit.map(|v| 0.5 * 0.8 * v),
                [0.9, 0.9, 0.9],
                [0.1; 3],
                [0.2; 3],
            ],
        )
        .unwrap();
        let shading = Plane::from_vec(4, 1, vec![0.8, 0.5, f32::NAN, 0.4]).unwrap();
        let tint =
            Rgb::from_vec(4, 1, vec![unit, [1.0; 3], [1.0; 3], [f32::NAN, 1.0, 1.0]]).unwrap();
        let r = split_with_rgb_shading(&image, &shading, &tint);
        let t = r.tint.as_ref().unwrap();
        for i in 0..4 {
            assert!((luminance(t.data[i]) - 1.0).abs() < 1e-5);
            for c in 0..3 {
                let a = r.albedo.data[i][c];
                assert!((0.0..=1.0).contains(&a));
                assert!((a * r.shading.data[i] * t.data[i][c] - image.data[i][c]).abs() < 1e-5);
            }
        }
        // The warm pixel's albedo is grey: its colour went to the shading.
        assert!(
            r.albedo.data[0].iter().all(|&a| (a - 0.5).abs() < 1e-4),
            "{:?}",
            r.albedo.data[0]
        );
        // Shading 0.5 under a 0.9 pixel is raised to keep albedo <= 1.
        assert!((r.shading.data[1] - 0.9).abs() < 1e-5);
        // NaN shading and a NaN colour fall back to the pixel and to white.
        assert!(r.shading.data[2].is_finite() && t.data[3] == [1.0; 3]);
    }
}
