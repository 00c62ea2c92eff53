//! The `intrinsic` slot: a network that splits RGB into albedo and shading.
//!
//! Input `[1, 3, H, W]` RGB in \[0,1\] (`input = "srgb"` by default or
//! `"linear"`; optional ImageNet `normalize`). Output, chosen by its channel count:
//!
//! - `[1, 1, H, W]`: grey **inverse shading** `x = 1/(1+S)` in (0,1], the
//!   encoding of Careaga and Aksoy's intrinsic networks (the paper's
//!   checkpoints converted to ONNX); `S = 1/x - 1`;
//! - `[1, 3, H, W]`: linear albedo in \[0,1\]; the shading is then
//!   `luminance(I) / luminance(A)`.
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

/// Albedo and shading from `image` and a shading estimate of its size,
/// with `albedo * shading == image` and albedo in \[0,1\].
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
    Intrinsic { albedo, shading: s }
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
    }
}
