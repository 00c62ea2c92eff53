//! The `light` slot: a network that reads a background's light direction
//! from the image (the shadows its props cast, their lit and dark sides),
//! which a fit to a floor and a wall cannot see.
//!
//! Input `[1, 4, H, W]`: the background, sRGB-encoded RGB in \[0,1\], plus
//! a plane of zeros (the normals network's whole-scene input, whose body
//! the shipped model starts from), or `[1, 3, H, W]` without it. The image
//! is resized, not padded, so its long side is the slot's working size
//! (192 by default) and both sides are multiples of the slot's multiple:
//! padded edges would read as scene. Output `[1, 3]` (or `[3]`): the
//! direction toward the light in camera space (x right, y up, z toward the
//! viewer; DESIGN §1), any length. The light's strength and ambient are the
//! classical least-squares fit's to the background's shading
//! ([`with_direction`](crate::light::with_direction) says why), so the level
//! still comes from the decomposition the composite is built in.

use glam::Vec3;

use super::{append_mask, encode_rgb, Runner};
use crate::buffer::{Normals, Plane, Rgb};
use crate::error::{Error, Result};
use crate::infer::config::{InputEncoding, Normalization};
use crate::light::{fit_light, with_direction, LightEstimator, LightFit};
use crate::resample::{fit_within, resize_rgb};

use super::super::slots::{self, Slot};

/// A light-direction network in the `light` slot.
#[derive(Clone, Debug)]
pub struct OnnxLight {
    runner: Runner,
    name: String,
}

/// `v` rounded to the nearest multiple of `m` (at least `m`).
fn nearest_multiple(v: usize, m: usize) -> usize {
    let m = m.max(1);
    ((v + m / 2) / m).max(1) * m
}

impl OnnxLight {
    /// Wraps a runner bound to the `light` slot.
    #[must_use]
    pub fn new(runner: Runner) -> Self {
        let name = format!("onnx {}", runner.model.source().display());
        Self { runner, name }
    }

    /// The size the network sees `width x height` at: the model's fixed
    /// size, else the working long side with both sides rounded to the
    /// multiple (a slight change of aspect, which the shipped model learned
    /// to ignore).
    #[must_use]
    pub fn input_size(&self, width: usize, height: usize) -> (usize, usize) {
        match slots::fixed_size(&self.runner.model) {
            Some((fh, fw)) => (fw, fh),
            None => {
                let (w, h) = fit_within(width, height, self.runner.size);
                let m = self.runner.multiple;
                (nearest_multiple(w, m), nearest_multiple(h, m))
            }
        }
    }

    /// The unit direction toward the light the network reads from `image`
    /// (linear RGB).
    pub fn direction(&self, image: &Rgb) -> Result<Vec3> {
        if image.width == 0 || image.height == 0 {
            return Err(Error::Invalid("light: the background is empty".into()));
        }
        let (w, h) = self.input_size(image.width, image.height);
        let small = resize_rgb(image, w, h);
        let mut t = encode_rgb(&small, InputEncoding::Srgb, Normalization::None);
        if slots::input_channels(Slot::Light, &self.runner.model) == 4 {
            append_mask(&mut t, &small, None)?;
        }
        let (_, out) = self
            .runner
            .model
            .run(&t.data, &[1, t.channels, t.height, t.width])?;
        let [x, y, z] = out[..] else {
            return Err(self.runner.error(format!(
                "returned {} values; the light contract expects 3 (x, y, z toward the light)",
                out.len()
            )));
        };
        let d = Vec3::new(x, y, z);
        if !d.is_finite() || d.length() < 1e-6 {
            return Err(self.runner.error(format!(
                "returned the direction {d}, which is zero or not finite"
            )));
        }
        Ok(d.normalize())
    }
}

impl LightEstimator for OnnxLight {
    fn name(&self) -> &str {
        &self.name
    }

    fn estimate(
        &self,
        image: &Rgb,
        shading: &Plane,
        normals: &Normals,
        valid: &Plane,
    ) -> Result<LightFit> {
        let d = self.direction(image)?;
        with_direction(
            fit_light(shading, normals, valid)?,
            d,
            shading,
            normals,
            valid,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sides_round_to_the_nearest_multiple() {
        assert_eq!(nearest_multiple(128, 32), 128);
        assert_eq!(nearest_multiple(144, 32), 160);
        assert_eq!(nearest_multiple(143, 32), 128);
        assert_eq!(nearest_multiple(5, 32), 32);
        assert_eq!(nearest_multiple(7, 0), 7);
    }
}
