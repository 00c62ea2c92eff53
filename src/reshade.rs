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

/// How far re-shading may move the object's mean shading from its Lambertian
/// input's: +-15%. On the training renders the true shading inside an object
/// is on average ~20% below the Lambertian (occlusion the ambient term
/// ignores), and the networks learn that; on photographs the same correction
/// darkened every shared composite (median 0.65x, down to 0.37x), and the
/// level of a light the user set is the user's. So the network refines the
/// pattern (shadows, occlusion, interreflection) and may correct the level
/// only this far ([`guard_level`]).
pub const LEVEL_BAND: f32 = 0.15;

/// Scales `refined` so that its mean inside the object (`mask > 0.5`) is
/// within `band` of `lambertian`'s (the ratio clamped to `[1 - band, 1 +
/// band]`); unchanged when the ratio is already inside, or when the object or
/// the Lambertian mean is empty or zero.
pub fn guard_level(refined: &mut Plane, lambertian: &Plane, mask: &Plane, band: f32) {
    let (mut r, mut l) = (0.0f64, 0.0f64);
    for ((&m, &a), &b) in mask.data.iter().zip(&refined.data).zip(&lambertian.data) {
        if m > 0.5 {
            r += f64::from(a);
            l += f64::from(b);
        }
    }
    if !(r > 1e-9 && l > 1e-9) {
        return;
    }
    let ratio = r / l;
    let band = f64::from(band.clamp(0.0, 1.0));
    let target = ratio.clamp(1.0 - band, 1.0 + band);
    if target != ratio {
        let k = (target / ratio) as f32;
        refined.data.iter_mut().for_each(|v| *v *= k);
    }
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
    fn the_level_guard_keeps_the_mean_within_the_band_and_the_pattern() {
        let row = |v: [f32; 4]| Plane::from_vec(4, 1, v.to_vec()).unwrap();
        let mask = row([1.0, 1.0, 1.0, 0.0]);
        let lam = Plane::filled(4, 1, 1.0);
        // Mean 0.5 inside: scaled up to 0.85, the pattern kept.
        let mut dark = row([0.25, 0.5, 0.75, 9.0]);
        guard_level(&mut dark, &lam, &mask, LEVEL_BAND);
        let mean = (dark.data[0] + dark.data[1] + dark.data[2]) / 3.0;
        assert!((mean - 0.85).abs() < 1e-5, "{mean}");
        assert!((dark.data[2] / dark.data[0] - 3.0).abs() < 1e-5);
        // Inside the band: untouched.
        let mut near = row([0.9, 1.0, 1.1, 0.0]);
        let before = near.clone();
        guard_level(&mut near, &lam, &mask, LEVEL_BAND);
        assert_eq!(near, before);
        // No object or black Lambertian: untouched, no NaN.
        let mut any = Plane::filled(4, 1, 2.0);
        guard_level(&mut any, &lam, &Plane::filled(4, 1, 0.0), LEVEL_BAND);
        guard_level(&mut any, &Plane::filled(4, 1, 0.0), &mask, LEVEL_BAND);
        assert!(any.data.iter().all(|&v| v == 2.0));
    }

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
