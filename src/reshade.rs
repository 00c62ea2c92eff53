//! The re-shading stage (paper section 4.2): refines the composite's Lambertian
//! shading into realistic shading. Its inputs are the paper's nine channels,
//! plus, for models that take it, a tenth: whether the light was set by the
//! user ([`LIGHT_SET_CHANNEL`]).

use crate::buffer::{Normals, Plane, Rgb};
use crate::error::Result;
use crate::light::LightOrigin;

/// The nine input channels of the paper's re-shading network, at working resolution.
#[derive(Clone, Copy, Debug)]
pub struct ReshadeInput<'a> {
    /// Soft object mask `a` in \[0,1\].
    pub mask: &'a Plane,
    /// The composite with Lambertian shading, `A^c * S~c`, linear RGB.
    pub rgb: &'a Rgb,
    /// The composite Lambertian shading `S~c`.
    pub lambertian: &'a Plane,
    /// Camera-space normals.
    pub normals: &'a Normals,
    /// Relative depth in \[0,1\], larger = closer.
    pub depth: &'a Plane,
    /// Whether the light was estimated or set by the user (the tenth channel).
    pub origin: LightOrigin,
}

/// Channel order of the re-shading network's input tensor (the `reshade`
/// slot contract, shared by the shipped model, user models and `training/`).
pub const INPUT_CHANNELS: [&str; 9] = [
    "mask",
    "r",
    "g",
    "b",
    "inv_shading",
    "nx",
    "ny",
    "nz",
    "depth",
];

/// The optional tenth input channel: a constant plane, 1 when the light was
/// set by the user ([`LightOrigin::Set`]), 0 when the app estimated it.
///
/// An extension of the paper's contract, not in it: with only the nine
/// channels a network cannot tell a light whose level it should correct (an
/// estimate) from one whose level it must keep (the user's), and the
/// project's own model, trained on both, settled on a compromise that served
/// neither (`training/README.md`). Models with nine inputs (the paper's,
/// converted) still fit the slot; models with ten get this channel.
pub const LIGHT_SET_CHANNEL: &str = "light_set";

/// Encodes the nine channels as the network sees them: planar `f32`
/// `[9, H, W]` (NCHW without the batch axis), in [`INPUT_CHANNELS`] order:
/// mask in \[0,1\]; `A * S~` as linear RGB (not clamped); inverse Lambertian
/// shading `1 / (1 + S~)` in (0,1] (the paper's encoding); normals as
/// `(n + 1) / 2` in DESIGN §1 camera space; relative depth in \[0,1\] (1 = near).
/// Training data is made from this very function (`--layers` writes it as
/// `reshade_input.npy`), so training and inference cannot drift.
#[must_use]
pub fn encode_input(input: &ReshadeInput<'_>) -> Vec<f32> {
    let (w, h) = (input.mask.width, input.mask.height);
    let n = w * h;
    let mut out = vec![0.0f32; 9 * n];
    let (mask, rest) = out.split_at_mut(n);
    let (rgb, rest) = rest.split_at_mut(3 * n);
    let (inv, rest) = rest.split_at_mut(n);
    let (nrm, depth) = rest.split_at_mut(3 * n);
    for i in 0..n {
        mask[i] = input.mask.data[i].clamp(0.0, 1.0);
        let c = input.rgb.data[i];
        let nv = input.normals.data[i];
        for k in 0..3 {
            rgb[k * n + i] = c[k].max(0.0);
            nrm[k * n + i] = (nv[k] + 1.0) * 0.5;
        }
        inv[i] = 1.0 / (1.0 + input.lambertian.data[i].max(0.0));
        depth[i] = input.depth.data[i].clamp(0.0, 1.0);
    }
    out
}

/// [`encode_input`] followed by the [`LIGHT_SET_CHANNEL`] plane when
/// `channels` is 10: the tensor for a model with that many inputs.
#[must_use]
pub fn encode_input_channels(input: &ReshadeInput<'_>, channels: usize) -> Vec<f32> {
    let mut out = encode_input(input);
    if channels > INPUT_CHANNELS.len() {
        let set = match input.origin {
            LightOrigin::Estimated => 0.0,
            LightOrigin::Set => 1.0,
        };
        let n = input.mask.width * input.mask.height;
        out.resize(out.len() + n, set);
    }
    out
}

/// Decodes the network's output, inverse shading `x = 1 / (1 + S)`, into
/// shading `S = 1/x - 1`; `x` is clamped to [1e-3, 1] so `S` stays in [0, 999].
/// NaN stays NaN, so the caller's finiteness check catches a broken model.
#[must_use]
pub fn decode_inverse_shading(x: f32) -> f32 {
    1.0 / x.clamp(1e-3, 1.0) - 1.0
}

/// A method that turns the Lambertian composite shading into refined shading.
pub trait Reshader: Send + Sync {
    /// A short name for logs and the status bar.
    fn name(&self) -> &str;
    /// Refined composite shading, same size as the inputs.
    fn reshade(&self, input: &ReshadeInput<'_>) -> Result<Plane>;
}

/// No refinement: the Lambertian shading is passed through unchanged. This is
/// the honest built-in until a trained re-shading model is plugged in.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoReshade;

impl Reshader for NoReshade {
    fn name(&self) -> &str {
        "none (Lambertian passed through)"
    }

    fn reshade(&self, input: &ReshadeInput<'_>) -> Result<Plane> {
        Ok(input.lambertian.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    #[test]
    fn encoding_follows_the_contract() {
        let mask = Plane::filled(2, 1, 1.0);
        let rgb = Rgb::filled(2, 1, [0.2, 0.4, 0.6]);
        let lambertian = Plane::filled(2, 1, 1.0);
        let normals = Normals::filled(2, 1, Vec3::Z);
        let depth = Plane::filled(2, 1, 0.25);
        let input = ReshadeInput {
            mask: &mask,
            rgb: &rgb,
            lambertian: &lambertian,
            normals: &normals,
            depth: &depth,
            origin: LightOrigin::Set,
        };
        let t = encode_input(&input);
        let expect = [1.0, 0.2, 0.4, 0.6, 0.5, 0.5, 0.5, 1.0, 0.25];
        for (c, e) in expect.iter().enumerate() {
            assert_eq!(
                &t[2 * c..2 * c + 2],
                &[*e, *e],
                "channel {}",
                INPUT_CHANNELS[c]
            );
        }
        assert_eq!(encode_input_channels(&input, 9), t, "nine: the paper's");
        let ten = encode_input_channels(&input, 10);
        assert_eq!((&ten[..18], &ten[18..]), (&t[..], &[1.0, 1.0][..]));
        let estimated = ReshadeInput {
            origin: LightOrigin::Estimated,
            ..input
        };
        assert_eq!(&encode_input_channels(&estimated, 10)[18..], &[0.0, 0.0]);
        assert!((decode_inverse_shading(0.5) - 1.0).abs() < 1e-6);
        assert!(
            decode_inverse_shading(f32::NAN).is_nan(),
            "NaN must reach the caller's check"
        );
    }
}
