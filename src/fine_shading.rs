//! The object photo's fine shading, kept with the object when it is relit.
//!
//! Relighting replaces the object's shading with one rendered from its
//! normals, which are smooth: the photo's creases, contact darkening between
//! stacked parts and relief finer than the normals resolve are lost, and the
//! object looks flat. This moves a share of that fine shading into the
//! object's albedo before relighting, so it stays on the object whatever the
//! light: the part of the log shading that deviates from its local mean
//! (a mask-weighted Gaussian of [`SCALE`] of the crop's long side) is
//! multiplied into the albedo and divided out of the shading, so albedo x
//! shading still gives the crop back.
//!
//! Why a share and not all of it: fine shading also carries the old light's
//! direction (a crease lit from the left). Measured on the held-out render
//! composites' select scenes (`training/composite_eval.py`, estimated light,
//! 2026-12-24, before it shipped), half of it raised the PSNR inside the
//! object and, more, the PSNR once level and colour are forgiven (the
//! shading's shape), on both sets; all of it helped the shape less and cost
//! level. Not learned: a fixed filter, named for what it does.

use crate::buffer::Plane;
use crate::filter::masked_blur;
use crate::intrinsic::Intrinsic;

/// The share kept by default with a learned decomposition (`--fine-shading`,
/// `Options::fine_shading`).
pub const DEFAULT_SHARE: f32 = 0.5;

/// Scale below which shading counts as fine: the local mean's Gaussian
/// sigma, as a fraction of the crop's long side (3% chosen over 5% on the
/// same select scenes: equal PSNR, less of the old light's shape).
pub const SCALE: f32 = 0.03;
/// Largest fine-shading deviation moved, in log shading (before the share):
/// creases and contact darkening sit within it, while the terminator of a
/// hard light in the object's photo (a dark crescent with a sharp edge)
/// would otherwise come along as a seam under the new light.
pub const MAX_LOG: f32 = 0.4;
/// Shading floor before the logarithm (black pixels carry no shading).
const FLOOR: f32 = 1e-4;

/// The default share for a decomposition: [`DEFAULT_SHARE`] when its
/// shading is RGB (the learned layers, the only ones it was measured on),
/// none with grey shading (the classical Retinex, whose shading's fine
/// structure holds its own misclassified edges: moving half of them into
/// the albedo drew seams across the editor's demo ball).
#[must_use]
pub fn default_share(intrinsic: &Intrinsic) -> f32 {
    if intrinsic.tint.is_some() {
        DEFAULT_SHARE
    } else {
        0.0
    }
}

/// Moves `share` (clamped to \[0, 1\]) of the fine shading of `intrinsic`
/// into its albedo, weighted by the soft object `mask` (same size). Pixels
/// with mask 0 are left bit-for-bit alone; elsewhere albedo x shading is
/// unchanged, and the albedo stays within \[0, 1\] (the move is limited
/// where a channel would pass 1).
pub fn keep_on_albedo(intrinsic: &mut Intrinsic, mask: &Plane, share: f32) {
    let share = if share.is_finite() {
        share.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (w, h) = (mask.width, mask.height);
    if share == 0.0 || (intrinsic.shading.width, intrinsic.shading.height) != (w, h) {
        return;
    }
    let log_s = intrinsic.shading.map(|s| s.max(FLOOR).ln());
    let sigma = SCALE * w.max(h) as f32;
    let local = masked_blur(&log_s, mask, sigma, 0.0);
    let albedo = &mut intrinsic.albedo;
    let shading = &mut intrinsic.shading;
    for i in 0..mask.data.len() {
        let m = mask.data[i];
        if m <= 0.0 {
            continue;
        }
        let fine = (log_s.data[i] - local.data[i]).clamp(-MAX_LOG, MAX_LOG);
        let mut f = (share * m * fine).exp();
        let a = albedo.data[i];
        let top = a[0].max(a[1]).max(a[2]);
        if top > 0.0 {
            f = f.min(1.0 / top);
        }
        if !f.is_finite() || f <= 0.0 {
            continue;
        }
        albedo.data[i] = a.map(|c| c * f);
        shading.data[i] /= f;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::buffer::Rgb;

    /// A 200x150 grey crop (so the local mean's sigma, 6 px, is wide
    /// against the crease), shading 0.6 with a dark vertical crease
    /// (`crease`) at x = 100, the object in the middle (x 50..150).
    fn creased_by(crease: f32) -> (Intrinsic, Plane) {
        let (w, h) = (200, 150);
        let mut shading = Plane::filled(w, h, 0.6);
        let mut mask = Plane::filled(w, h, 0.0);
        for y in 0..h {
            shading.set(100, y, crease);
            for x in 50..150 {
                mask.set(x, y, 1.0);
            }
        }
        (Intrinsic::grey(Rgb::filled(w, h, [0.5; 3]), shading), mask)
    }

    fn creased() -> (Intrinsic, Plane) {
        creased_by(0.45)
    }

    fn products(i: &Intrinsic) -> Vec<f32> {
        i.albedo
            .data
            .iter()
            .zip(&i.shading.data)
            .map(|(a, s)| a[1] * s)
            .collect()
    }

    #[test]
    fn half_the_crease_moves_to_the_albedo_and_the_image_is_unchanged() {
        let (mut i, mask) = creased();
        let before = products(&i);
        keep_on_albedo(&mut i, &mask, 0.5);
        for (a, b) in products(&i).iter().zip(&before) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
        // The crease is 0.75x its neighbourhood in the shading (log -0.29,
        // a little less against the local mean); half of that, in log, is
        // now the albedo's.
        let at = |x| i.albedo.get(x, 75)[0];
        let ratio = at(75) / at(100);
        assert!((1.12..1.16).contains(&ratio), "albedo ratio {ratio}");
        // The rest stays in the shading: the two ratios make the image's.
        let shading_ratio = i.shading.get(75, 75) / i.shading.get(100, 75);
        assert!((ratio * shading_ratio - 0.6 / 0.45).abs() < 1e-4);
    }

    #[test]
    fn a_deep_dark_line_moves_no_more_than_the_cap() {
        // 6x darker than around it (a hard light's terminator): at most
        // MAX_LOG of it, times the share, reaches the albedo.
        let (mut i, mask) = creased_by(0.1);
        keep_on_albedo(&mut i, &mask, 0.5);
        let ratio = i.albedo.get(75, 75)[0] / i.albedo.get(100, 75)[0];
        let cap = (0.5 * MAX_LOG).exp();
        assert!((ratio - cap).abs() < 1e-3, "{ratio} vs {cap}");
    }

    #[test]
    fn the_default_share_is_for_rgb_shading_only() {
        let (grey, _) = creased();
        assert_eq!(default_share(&grey), 0.0);
        let (w, h) = (grey.shading.width, grey.shading.height);
        let tinted = Intrinsic {
            tint: Some(Rgb::filled(w, h, [1.0; 3])),
            ..grey
        };
        assert_eq!(default_share(&tinted), DEFAULT_SHARE);
    }

    #[test]
    fn outside_the_mask_and_at_share_zero_nothing_changes() {
        let (orig, mask) = creased();
        let mut i = orig.clone();
        keep_on_albedo(&mut i, &mask, 0.5);
        for y in 0..150 {
            for x in (0..50).chain(150..200) {
                assert_eq!(i.albedo.get(x, y), orig.albedo.get(x, y));
                assert_eq!(i.shading.get(x, y), orig.shading.get(x, y));
            }
        }
        for share in [0.0, f32::NAN, -1.0] {
            let mut j = orig.clone();
            keep_on_albedo(&mut j, &mask, share);
            assert_eq!(j.albedo.data, orig.albedo.data);
            assert_eq!(j.shading.data, orig.shading.data);
        }
    }

    #[test]
    fn smooth_shading_stays_and_albedo_never_passes_one() {
        let (w, h) = (32, 32);
        let mask = Plane::filled(w, h, 1.0);
        let mut flat = Intrinsic::grey(Rgb::filled(w, h, [0.5; 3]), Plane::filled(w, h, 0.7));
        keep_on_albedo(&mut flat, &mask, 1.0);
        assert!(flat.albedo.data.iter().all(|a| (a[0] - 0.5).abs() < 1e-5));
        // A bright spot on a near-white albedo, black pixels, all moved: the
        // albedo is capped at 1 and the product still holds.
        let mut shading = Plane::filled(w, h, 0.5);
        shading.set(16, 16, 4.0);
        shading.set(3, 3, 0.0);
        let mut i = Intrinsic::grey(Rgb::filled(w, h, [0.9, 0.8, 0.7]), shading);
        let before = products(&i);
        keep_on_albedo(&mut i, &mask, 1.0);
        assert!(i
            .albedo
            .data
            .iter()
            .all(|a| a.iter().all(|c| (0.0..=1.0 + 1e-6).contains(c))));
        assert!(i.shading.data.iter().all(|s| s.is_finite() && *s >= 0.0));
        for (a, b) in products(&i).iter().zip(&before) {
            assert!((a - b).abs() < 1e-4, "{a} vs {b}");
        }
    }
}
