//! Albedo harmonization (paper section 3.1): parametric edits of the object's
//! albedo — white balance, tone curve, exposure, saturation — so its colours
//! sit with the background's.
//!
//! The paper predicts the parameters with a network; the built-in estimates
//! them in closed form by matching statistics of the object's albedo to those
//! of its surroundings (log-domain means and spreads), each moved only part of
//! the way (`strength`, default 0.5): a red chair in a blue room should become
//! a red chair in blue light, not a blue chair. The same [`AlbedoEdit`] can be
//! set by hand (the editor's sliders).

use crate::buffer::{Plane, Rgb};
use crate::color::luminance;
use crate::error::Result;

/// Edit parameters, applied in this order: white balance, tone curve, exposure, saturation.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AlbedoEdit {
    /// Per-channel gains, normalised to unit luminance (so they change colour, not brightness).
    pub white_balance: [f32; 3],
    /// Tone-curve exponent around the object's mean: `x' = m (x / m)^curve`; 1 = identity, < 1 flattens.
    pub curve: f32,
    /// Exposure change in stops (`x' = x * 2^exposure`).
    pub exposure: f32,
    /// Saturation multiplier around luminance; 1 = identity, 0 = grey.
    pub saturation: f32,
    /// The pivot `m` of the tone curve (luminance of the object's geometric mean albedo).
    pub pivot: f32,
}

impl Default for AlbedoEdit {
    /// The identity edit.
    fn default() -> Self {
        Self {
            white_balance: [1.0; 3],
            curve: 1.0,
            exposure: 0.0,
            saturation: 1.0,
            pivot: 0.5,
        }
    }
}

impl AlbedoEdit {
    /// Whether applying this edit changes nothing (the pivot only matters
    /// with a curve).
    #[must_use]
    pub fn is_identity(&self) -> bool {
        *self
            == Self {
                pivot: self.pivot,
                ..Self::default()
            }
    }

    /// Reads an edit from JSON text: the edit itself (`{"white_balance": [r,
    /// g, b], "curve": .., "exposure": .., "saturation": .., "pivot": ..}`)
    /// or a layer export's `layers.json`, whose `albedo_edit` it is
    /// (`relight ... --albedo-edit`, to reproduce the editor's albedo).
    /// Every number must be finite, the gains and the pivot positive, the
    /// curve within \[0.05, 20\], the saturation within \[0, 100\] and the
    /// exposure within ±64 stops: anything else is an error, not clamped.
    pub fn parse(text: &str) -> crate::Result<Self> {
        let bad = |m: String| crate::Error::Invalid(format!("albedo edit: {m}"));
        let v: serde_json::Value = serde_json::from_str(text).map_err(|e| bad(e.to_string()))?;
        let v = v.get("albedo_edit").cloned().unwrap_or(v);
        let e: AlbedoEdit = serde_json::from_value(v).map_err(|e| bad(e.to_string()))?;
        let wb_ok = e
            .white_balance
            .iter()
            .all(|g| g.is_finite() && *g > 0.0 && *g < 1e3);
        if !wb_ok {
            return Err(bad(format!(
                "white_balance {:?} must be positive and finite",
                e.white_balance
            )));
        }
        if !(0.05..=20.0).contains(&e.curve) {
            return Err(bad(format!("curve {} must lie in [0.05, 20]", e.curve)));
        }
        if !(-64.0..=64.0).contains(&e.exposure) {
            return Err(bad(format!(
                "exposure {} must lie in [-64, 64] stops",
                e.exposure
            )));
        }
        if !(0.0..=100.0).contains(&e.saturation) {
            return Err(bad(format!(
                "saturation {} must lie in [0, 100]",
                e.saturation
            )));
        }
        if !(e.pivot.is_finite() && e.pivot > 0.0) {
            return Err(bad(format!(
                "pivot {} must be positive and finite",
                e.pivot
            )));
        }
        Ok(e)
    }
}

/// Bounds of the automatic estimate (hand-set edits are not bounded): an
/// automatic edit must never be drastic, because the statistics of a small or
/// uniform object (a white chair has almost no spread of albedo) say little.
/// White-balance gain per channel, at most this factor either way.
pub const AUTO_MAX_GAIN: f32 = 1.4;
/// Tone-curve exponent, at most this factor either way.
pub const AUTO_MAX_CURVE: f32 = 1.3;
/// Exposure change, at most this many stops either way.
pub const AUTO_MAX_STOPS: f32 = 1.5;
/// Saturation multiplier, at most this factor either way.
pub const AUTO_MAX_SATURATION: f32 = 1.5;

/// Statistics of an albedo region used for matching.
#[derive(Clone, Copy, Debug)]
struct Stats {
    /// Geometric-mean RGB.
    geo: [f32; 3],
    /// Standard deviation of log luminance.
    log_spread: f32,
    /// Mean relative chroma `|c - L| / L`.
    chroma: f32,
}

fn stats(albedo: &Rgb, weight: &Plane) -> Option<Stats> {
    const EPS: f32 = 1e-3;
    let (mut w_sum, mut log_sum, mut ll_sum, mut l2_sum, mut ch_sum) =
        (0.0f64, [0.0f64; 3], 0.0f64, 0.0f64, 0.0f64);
    for (p, &w) in albedo.data.iter().zip(&weight.data) {
        if w <= 0.0 {
            continue;
        }
        let w = f64::from(w);
        for c in 0..3 {
            log_sum[c] += w * f64::from((p[c] + EPS).ln());
        }
        let l = luminance(*p) + EPS;
        let ll = f64::from(l.ln());
        ll_sum += w * ll;
        l2_sum += w * ll * ll;
        let chroma = ((p[0] - l).abs() + (p[1] - l).abs() + (p[2] - l).abs()) / (3.0 * l);
        ch_sum += w * f64::from(chroma);
        w_sum += w;
    }
    if w_sum < 1.0 {
        return None;
    }
    let geo = [0, 1, 2].map(|c| ((log_sum[c] / w_sum).exp() as f32 - EPS).max(EPS));
    let mean_ll = ll_sum / w_sum;
    let var = (l2_sum / w_sum - mean_ll * mean_ll).max(0.0);
    Some(Stats {
        geo,
        log_spread: var.sqrt() as f32,
        chroma: (ch_sum / w_sum) as f32,
    })
}

/// Estimates an edit moving the object's albedo statistics (`object` weighted
/// by `object_weight`) a fraction `strength` in \[0,1\] of the way toward those
/// of `surround` weighted by `surround_weight` (both albedos from the same
/// decomposition, so they share a scale). Identity when either region is empty.
#[must_use]
pub fn estimate_edit(
    object: &Rgb,
    object_weight: &Plane,
    surround: &Rgb,
    surround_weight: &Plane,
    strength: f32,
) -> AlbedoEdit {
    let k = strength.clamp(0.0, 1.0);
    let (Some(fg), Some(bg)) = (
        stats(object, object_weight),
        stats(surround, surround_weight),
    ) else {
        return AlbedoEdit::default();
    };
    // White balance: move the object's mean chromaticity toward the surround's.
    let (lf, lb) = (luminance(fg.geo), luminance(bg.geo));
    let mut wb = [0, 1, 2].map(|c| {
        ((bg.geo[c] / lb) / (fg.geo[c] / lf))
            .powf(k)
            .clamp(1.0 / AUTO_MAX_GAIN, AUTO_MAX_GAIN)
    });
    let lw = luminance(wb);
    wb = wb.map(|g| g / lw);
    // Tone curve: match the spread of log luminance.
    let curve = if fg.log_spread > 1e-3 {
        (bg.log_spread / fg.log_spread)
            .powf(k)
            .clamp(1.0 / AUTO_MAX_CURVE, AUTO_MAX_CURVE)
    } else {
        1.0
    };
    // Exposure: match the geometric-mean luminance.
    let exposure = (k * (lb / lf).log2()).clamp(-AUTO_MAX_STOPS, AUTO_MAX_STOPS);
    let mut edit = AlbedoEdit {
        white_balance: wb,
        curve,
        exposure,
        saturation: 1.0,
        pivot: lf.max(1e-3),
    };
    // Saturation: match the mean relative chroma, measured after the other edits
    // (white balance already moves the chroma).
    if let Some(edited) = stats(&apply_edit_image(object, &edit), object_weight) {
        if edited.chroma > 1e-3 {
            edit.saturation = (bg.chroma / edited.chroma)
                .powf(k)
                .clamp(1.0 / AUTO_MAX_SATURATION, AUTO_MAX_SATURATION);
        }
    }
    edit
}

/// Which parts of an [`AlbedoEdit`] an automatic estimate may set; the
/// others stay at the identity (`relight harmonize --albedo-parts`). The
/// default is the harmonizer's ([`AlbedoHarmonizer::default_parts`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct AlbedoParts {
    pub white_balance: bool,
    pub curve: bool,
    pub exposure: bool,
    pub saturation: bool,
}

impl AlbedoParts {
    /// Every part: the statistics match of the classical pipeline.
    pub const ALL: Self = Self {
        white_balance: true,
        curve: true,
        exposure: true,
        saturation: true,
    };
    /// No part: the estimate is the identity.
    pub const NONE: Self = Self {
        white_balance: false,
        curve: false,
        exposure: false,
        saturation: false,
    };

    /// Parses `all`, `none` or a comma-separated list of `white-balance`,
    /// `curve`, `exposure` and `saturation`.
    pub fn parse(text: &str) -> Result<Self> {
        let text = text.trim();
        match text {
            "all" => return Ok(Self::ALL),
            "none" => return Ok(Self::NONE),
            _ => {}
        }
        let mut p = Self::NONE;
        for part in text.split(',').map(str::trim) {
            match part {
                "white-balance" | "wb" => p.white_balance = true,
                "curve" => p.curve = true,
                "exposure" => p.exposure = true,
                "saturation" => p.saturation = true,
                other => {
                    return Err(crate::Error::Invalid(format!(
                        "albedo parts: unknown part {other:?} (expected all, none, or a list of \
                         white-balance, curve, exposure, saturation)"
                    )))
                }
            }
        }
        Ok(p)
    }

    /// `edit` with the parts not selected set back to the identity.
    #[must_use]
    pub fn restrict(self, edit: AlbedoEdit) -> AlbedoEdit {
        let id = AlbedoEdit::default();
        AlbedoEdit {
            white_balance: if self.white_balance {
                edit.white_balance
            } else {
                id.white_balance
            },
            curve: if self.curve { edit.curve } else { id.curve },
            exposure: if self.exposure {
                edit.exposure
            } else {
                id.exposure
            },
            saturation: if self.saturation {
                edit.saturation
            } else {
                id.saturation
            },
            pivot: edit.pivot,
        }
    }
}

/// Applies `edit` to one linear albedo value; the result is clamped to \[0,1\].
#[inline]
#[must_use]
pub fn apply_edit(p: [f32; 3], edit: &AlbedoEdit) -> [f32; 3] {
    let gain = 2f32.powf(edit.exposure);
    let m = edit.pivot.max(1e-3);
    let mut c = [0, 1, 2].map(|i| {
        let v = (p[i] * edit.white_balance[i]).max(0.0);
        // Bounded before the saturation step, so an extreme edit (a steep
        // curve on a bright pixel) saturates to white instead of inf - inf = NaN.
        (m * (v / m).powf(edit.curve) * gain).min(1e6)
    });
    let l = luminance(c);
    c = c.map(|v| (l + edit.saturation * (v - l)).clamp(0.0, 1.0));
    c
}

/// Applies `edit` to every pixel of `albedo`.
#[must_use]
pub fn apply_edit_image(albedo: &Rgb, edit: &AlbedoEdit) -> Rgb {
    albedo.map(|p| apply_edit(p, edit))
}

/// A method that estimates the object's albedo edit (paper section 3.1)
/// for [`crate::pipeline::AlbedoMode::Auto`]. The built-in is [`StatisticsHarmonizer`]; the
/// `albedo` model slot ([`crate::infer`]) plugs in a network.
pub trait AlbedoHarmonizer: Send + Sync {
    /// A short name for logs and the status bar.
    fn name(&self) -> &str;
    /// The edit for the object selected by the soft `mask` in the working
    /// crop's albedo `albedo` (linear RGB), moved `strength` in \[0,1\] of the
    /// way from the identity.
    fn estimate(&self, albedo: &Rgb, mask: &Plane, strength: f32) -> Result<AlbedoEdit>;
    /// The parts of its estimate that apply unless the user names them, for
    /// a decomposition with RGB shading (`rgb_shading`: the light's colour is
    /// in the shading) or grey shading. Default: all of them (a network's
    /// estimate is applied whole).
    fn default_parts(&self, rgb_shading: bool) -> AlbedoParts {
        let _ = rgb_shading;
        AlbedoParts::ALL
    }
}

/// Closed-form statistics matching of the object's albedo against its
/// surroundings in the crop (mask 0) ([`estimate_edit`]).
#[derive(Clone, Copy, Debug, Default)]
pub struct StatisticsHarmonizer;

impl AlbedoHarmonizer for StatisticsHarmonizer {
    fn name(&self) -> &str {
        "statistics matching"
    }

    fn estimate(&self, albedo: &Rgb, mask: &Plane, strength: f32) -> Result<AlbedoEdit> {
        let surround = mask.map(|m| if m <= 0.0 { 1.0 } else { 0.0 });
        Ok(estimate_edit(albedo, mask, albedo, &surround, strength))
    }

    /// With RGB shading (the learned decomposition) none: the light's colour
    /// is already out of the albedo, and moving the object's level, contrast
    /// or colour toward its surroundings only made held-out composites worse,
    /// with or without a camera change on the object
    /// (`training/composite_eval.py`, README "Albedo harmonization"). With
    /// grey shading (classical Retinex), whose albedo keeps the light's
    /// colour, all of them.
    fn default_parts(&self, rgb_shading: bool) -> AlbedoParts {
        if rgb_shading {
            AlbedoParts::NONE
        } else {
            AlbedoParts::ALL
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn albedo_parts_parse_by_name_and_restrict_an_edit_to_those_parts() {
        assert_eq!(AlbedoParts::parse("all").unwrap(), AlbedoParts::ALL);
        assert_eq!(AlbedoParts::parse(" none ").unwrap(), AlbedoParts::NONE);
        let p = AlbedoParts::parse("exposure, curve").unwrap();
        assert_eq!(
            p,
            AlbedoParts {
                exposure: true,
                curve: true,
                ..AlbedoParts::NONE
            }
        );
        let err = AlbedoParts::parse("exposure,hue").unwrap_err().to_string();
        assert!(err.contains("\"hue\""), "{err}");
        assert!(AlbedoParts::parse("").is_err());
        let e = AlbedoEdit {
            white_balance: [1.2, 0.9, 1.1],
            curve: 0.7,
            exposure: -0.5,
            saturation: 1.3,
            pivot: 0.3,
        };
        let r = p.restrict(e);
        assert_eq!((r.curve, r.exposure), (0.7, -0.5));
        assert_eq!((r.white_balance, r.saturation), ([1.0; 3], 1.0));
        assert_eq!(AlbedoParts::ALL.restrict(e), e);
        assert!(AlbedoParts::NONE.restrict(e).is_identity());
        assert!(!r.is_identity());
    }

    #[test]
    fn an_edit_parses_alone_or_from_a_layer_record_and_bad_numbers_are_errors() {
        let e = AlbedoEdit {
            exposure: 0.5,
            ..AlbedoEdit::default()
        };
        let text = serde_json::to_string(&e).unwrap();
        assert_eq!(AlbedoEdit::parse(&text).unwrap(), e);
        let layers = format!("{{\"crop\": [0, 0, 4, 4], \"albedo_edit\": {text}}}");
        assert_eq!(AlbedoEdit::parse(&layers).unwrap(), e);
        // The most extreme edit that parses still gives finite pixels.
        let steep = AlbedoEdit {
            white_balance: [999.0; 3],
            curve: 20.0,
            exposure: 64.0,
            saturation: 100.0,
            pivot: 1e-9,
        };
        let steep = AlbedoEdit::parse(&serde_json::to_string(&steep).unwrap()).unwrap();
        assert!(apply_edit([1.0, 0.5, 0.0], &steep)
            .iter()
            .all(|v| v.is_finite()));
        for bad in [
            "",
            "[]",
            r#"{"white_balance": [1, 1, 1]}"#,
            &text.replace("\"curve\":1.0", "\"curve\":0.0"),
            &text.replace("\"exposure\":0.5", "\"exposure\":1e30"),
            &text.replace("\"pivot\":0.5", "\"pivot\":-1"),
            &text.replace("[1.0,1.0,1.0]", "[1.0,0.0,1.0]"),
        ] {
            assert!(AlbedoEdit::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn identity_edit_changes_nothing() {
        let e = AlbedoEdit::default();
        for p in [[0.1, 0.5, 0.9], [0.0, 0.0, 0.0], [1.0, 1.0, 1.0]] {
            let q = apply_edit(p, &e);
            for c in 0..3 {
                assert!((p[c] - q[c]).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn full_strength_matches_means() {
        let fg = Rgb::filled(8, 8, [0.45, 0.35, 0.3]);
        let bg = Rgb::filled(8, 8, [0.3, 0.32, 0.4]);
        let w = Plane::filled(8, 8, 1.0);
        let e = estimate_edit(&fg, &w, &bg, &w, 1.0);
        let out = apply_edit([0.45, 0.35, 0.3], &e);
        for c in 0..3 {
            assert!((out[c] - bg.data[0][c]).abs() < 0.02, "{out:?}");
        }
        // Zero strength is the identity.
        let e0 = estimate_edit(&fg, &w, &bg, &w, 0.0);
        let out0 = apply_edit([0.45, 0.35, 0.3], &e0);
        assert!((out0[0] - 0.45).abs() < 1e-4);
        // Empty regions give the identity.
        let none = Plane::filled(8, 8, 0.0);
        assert_eq!(
            estimate_edit(&fg, &none, &bg, &w, 1.0),
            AlbedoEdit::default()
        );
    }

    #[test]
    fn half_strength_goes_part_way() {
        let fg = Rgb::filled(4, 4, [0.8, 0.8, 0.8]);
        let bg = Rgb::filled(4, 4, [0.2, 0.2, 0.2]);
        let w = Plane::filled(4, 4, 1.0);
        let out = apply_edit([0.8; 3], &estimate_edit(&fg, &w, &bg, &w, 0.5));
        assert!(out[0] < 0.8 && out[0] > 0.2);
    }

    proptest! {
        #[test]
        fn output_in_range(r in 0.0f32..1.0, g in 0.0f32..1.0, b in 0.0f32..1.0,
                           ex in -3.0f32..3.0, sat in 0.0f32..2.0, curve in 0.5f32..2.0) {
            let e = AlbedoEdit { white_balance: [1.2, 1.0, 0.7], curve, exposure: ex, saturation: sat, pivot: 0.3 };
            let q = apply_edit([r, g, b], &e);
            prop_assert!(q.iter().all(|v| (0.0..=1.0).contains(v)));
        }
    }
}
