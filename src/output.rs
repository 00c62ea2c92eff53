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
use crate::shadow::ShadowLayer;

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

/// Applies `change` to `raster` under the full-resolution `mask`, and the
/// `shadow` (if any) to the background's share of every pixel it reaches:
/// `out = I * ((1 - a) * (1 - darkening) + a * ratio)`. Pixels with `a = 0`
/// that the shadow does not reach are never touched.
pub fn apply_change(
    raster: &mut Raster,
    mask: &Plane,
    change: &ObjectChange,
    shadow: Option<&ShadowLayer>,
    transfer: Transfer,
) {
    let rect = change.rect;
    let (lw, lh) = (change.ratio.width, change.ratio.height);
    if lw == 0 || lh == 0 || rect.width == 0 || rect.height == 0 {
        return;
    }
    let region = shadow.map_or(rect, |s| union(rect, s.extent));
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
    let inside = |x: usize, y: usize| {
        x >= rect.x && y >= rect.y && x < rect.x + rect.width && y < rect.y + rect.height
    };
    raster.modify_linear(region, transfer, |x, y, p| {
        let a = if inside(x, y) { mask.get(x, y) } else { 0.0 };
        let dark = shadow.and_then(|s| s.darkening_at(x, y));
        if a <= 0.0 {
            let d = dark?;
            return Some([0, 1, 2].map(|c| p[c] * (1.0 - d[c])));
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
        let d = dark.unwrap_or([0.0; 3]);
        Some([0, 1, 2].map(|c| p[c] * ((1.0 - a) * (1.0 - d[c]) + a * ratio[c])))
    });
}

/// The smallest rectangle holding both.
#[must_use]
pub fn union(a: Rect, b: Rect) -> Rect {
    let x0 = a.x.min(b.x);
    let y0 = a.y.min(b.y);
    let x1 = (a.x + a.width).max(b.x + b.width);
    let y1 = (a.y + a.height).max(b.y + b.height);
    Rect {
        x: x0,
        y: y0,
        width: x1 - x0,
        height: y1 - y0,
    }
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
            None,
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
