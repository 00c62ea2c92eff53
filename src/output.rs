//! Full-resolution output (DESIGN §4): the object's change is computed at a
//! working resolution as a per-channel ratio `new / old`, brought up to the
//! input's resolution by guided upsampling (the linear model of He et al.'s
//! guided filter fitted at low resolution, with the log luminance of the
//! original as guide, evaluated at full resolution — so edges of the ratio
//! follow the full-resolution image), and multiplied into the original pixels
//! under the full-resolution mask: `out = I * (1 - a + a * ratio)`. Pixels with
//! `a = 0` are never touched, so they stay byte-identical.

use crate::buffer::{Plane, Rect, Rgb};
use crate::color::{luminance, Transfer};
use crate::filter::guided_coefficients;
use crate::raster::Raster;
use crate::resample::sample_bilinear;

/// Offset inside the logarithms, in linear units, so black pixels stay finite.
const LOG_EPS: f32 = 1e-3;

/// The object's change at working resolution and where it maps to in the full image.
#[derive(Clone, Debug)]
pub struct ObjectChange {
    /// The region of the full image the working crop covers.
    pub rect: Rect,
    /// Per-channel multiplicative change `new / old` at working resolution.
    pub ratio: Rgb,
    /// The original crop at working resolution (linear RGB), the upsampling guide.
    pub original: Rgb,
}

/// Guided-upsampling radius (working pixels) and regularisation (log units squared).
const RADIUS: usize = 2;
const EPS: f32 = 0.01;

/// Applies `change` to `raster` under the full-resolution `mask`.
pub fn apply_change(raster: &mut Raster, mask: &Plane, change: &ObjectChange, transfer: Transfer) {
    let rect = change.rect;
    let (lw, lh) = (change.ratio.width, change.ratio.height);
    if lw == 0 || lh == 0 || rect.width == 0 || rect.height == 0 {
        return;
    }
    let same_size = (lw, lh) == (rect.width, rect.height);
    let guide = change.original.map(|p| (luminance(p) + LOG_EPS).ln());
    let coeffs: Vec<(Plane, Plane)> = (0..3)
        .map(|c| {
            let t = change.ratio.map(|r| r[c].max(1e-6).ln());
            guided_coefficients(&guide, &t, RADIUS, EPS)
        })
        .collect();
    let sx = lw as f32 / rect.width as f32;
    let sy = lh as f32 / rect.height as f32;
    raster.modify_linear(rect, transfer, |x, y, p| {
        let a = mask.get(x, y);
        if a <= 0.0 {
            return None;
        }
        let ratio = if same_size {
            change.ratio.get(x - rect.x, y - rect.y)
        } else {
            let u = (x - rect.x) as f32 + 0.5;
            let v = (y - rect.y) as f32 + 0.5;
            let (lx, ly) = (u * sx - 0.5, v * sy - 0.5);
            let g = (luminance(p) + LOG_EPS).ln();
            [0, 1, 2].map(|c| {
                let (ca, cb) = &coeffs[c];
                (sample_bilinear(ca, lx, ly) * g + sample_bilinear(cb, lx, ly)).exp()
            })
        };
        Some([0, 1, 2].map(|c| p[c] * (1.0 - a + a * ratio[c])))
    });
}

/// The ratio `new / old` per channel with the logarithm offset, for building an [`ObjectChange`].
#[must_use]
pub fn change_ratio(new: &Rgb, old: &Rgb) -> Rgb {
    new.zip_map(old, |n, o| {
        [0, 1, 2].map(|c| (n[c].max(0.0) + LOG_EPS) / (o[c].max(0.0) + LOG_EPS))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_ratio_upsamples_exactly_and_outside_is_untouched() {
        let full = Rgb::filled(40, 30, [0.3, 0.2, 0.1]);
        let mut raster = Raster::from_linear_u8(&full, Transfer::Srgb);
        let orig = raster.clone();
        let mut mask = Plane::filled(40, 30, 0.0);
        for y in 10..20 {
            for x in 10..30 {
                mask.set(x, y, 1.0);
            }
        }
        let rect = Rect {
            x: 5,
            y: 5,
            width: 30,
            height: 20,
        };
        let low = Rgb::filled(15, 10, [0.3, 0.2, 0.1]);
        let ratio = Rgb::filled(15, 10, [2.0, 1.0, 0.5]);
        apply_change(
            &mut raster,
            &mask,
            &ObjectChange {
                rect,
                ratio,
                original: low,
            },
            Transfer::Srgb,
        );
        let lin = raster.to_linear(Transfer::Srgb);
        let p = lin.get(15, 15);
        assert!(
            (p[0] - 0.6).abs() < 0.01 && (p[2] - 0.05).abs() < 0.01,
            "{p:?}"
        );
        let (Raster::Rgb8(a), Raster::Rgb8(b)) = (&raster, &orig) else {
            panic!()
        };
        assert_eq!(a.get_pixel(7, 7), b.get_pixel(7, 7));
        assert_eq!(a.get_pixel(0, 0), b.get_pixel(0, 0));
    }
}
