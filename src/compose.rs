//! Compositing in the intrinsic domain (paper eq. 3) and placing an object
//! image onto a background (the naive paste that `compose` harmonizes).

use rayon::prelude::*;

use crate::buffer::{Plane, Rect, Rgb};
use crate::color::Transfer;
use crate::raster::Raster;
use crate::resample::{resize_plane, resize_rgb};

/// `a * fg + (1 - a) * bg` per channel, for albedo layers (`A^c`).
#[must_use]
pub fn blend_rgb(fg: &Rgb, bg: &Rgb, mask: &Plane) -> Rgb {
    let mut out = bg.clone();
    out.data
        .par_iter_mut()
        .zip(&fg.data)
        .zip(&mask.data)
        .for_each(|((o, f), &a)| {
            for c in 0..3 {
                o[c] = a * f[c] + (1.0 - a) * o[c];
            }
        });
    out
}

/// `a * fg + (1 - a) * bg`, for shading layers (`S^c`).
#[must_use]
pub fn blend_plane(fg: &Plane, bg: &Plane, mask: &Plane) -> Plane {
    let mut out = bg.clone();
    out.data
        .par_iter_mut()
        .zip(&fg.data)
        .zip(&mask.data)
        .for_each(|((o, &f), &a)| *o = a * f + (1.0 - a) * *o);
    out
}

/// The product `A * S` per pixel.
#[must_use]
pub fn recombine(albedo: &Rgb, shading: &Plane) -> Rgb {
    albedo.zip_map(shading, |a, s| [a[0] * s, a[1] * s, a[2] * s])
}

/// Where and how large to paste an object onto a background.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Placement {
    /// Centre of the object in background pixels (x right, y down).
    pub center: [f32; 2],
    /// Size factor applied to the object image (1 = its own pixel size).
    pub scale: f32,
}

impl Placement {
    /// The default placement: centred horizontally, resting in the lower half,
    /// scaled so the object is at most half the background's height and width.
    #[must_use]
    pub fn default_for(bg_w: usize, bg_h: usize, fg_w: usize, fg_h: usize) -> Self {
        let scale =
            (0.5 * bg_h as f32 / fg_h.max(1) as f32).min(0.5 * bg_w as f32 / fg_w.max(1) as f32);
        let h = fg_h as f32 * scale;
        Self {
            center: [
                bg_w as f32 / 2.0,
                (bg_h as f32 - h / 2.0 - 0.05 * bg_h as f32).max(h / 2.0),
            ],
            scale,
        }
    }

    /// The object's rectangle in background pixels (may extend past the frame), as `(x0, y0, w, h)`.
    #[must_use]
    pub fn footprint(&self, fg_w: usize, fg_h: usize) -> (i64, i64, usize, usize) {
        let w = ((fg_w as f32 * self.scale).round() as usize).max(1);
        let h = ((fg_h as f32 * self.scale).round() as usize).max(1);
        let x0 = (self.center[0] - w as f32 / 2.0).round() as i64;
        let y0 = (self.center[1] - h as f32 / 2.0).round() as i64;
        (x0, y0, w, h)
    }
}

/// Pastes `fg` (linear RGB) with its soft `fg_mask` onto `bg` at `placement`,
/// blending in linear light. Returns the composite (in `bg`'s storage type;
/// pixels the object does not cover stay byte-identical) and its full-size mask.
/// The object may lie partly outside the frame; `None` if it lies wholly outside.
#[must_use]
pub fn paste(
    bg: &Raster,
    fg: &Rgb,
    fg_mask: &Plane,
    placement: Placement,
    transfer: Transfer,
) -> Option<(Raster, Plane)> {
    let (bw, bh) = (bg.width(), bg.height());
    let (x0, y0, w, h) = placement.footprint(fg.width, fg.height);
    let fx0 = x0.max(0);
    let fy0 = y0.max(0);
    let fx1 = (x0 + w as i64).min(bw as i64);
    let fy1 = (y0 + h as i64).min(bh as i64);
    if fx1 <= fx0 || fy1 <= fy0 {
        return None;
    }
    let scaled = resize_rgb(fg, w, h);
    let scaled_mask = resize_plane(fg_mask, w, h);
    let mut mask = Plane::filled(bw, bh, 0.0);
    for y in fy0..fy1 {
        for x in fx0..fx1 {
            let a = scaled_mask
                .get((x - x0) as usize, (y - y0) as usize)
                .clamp(0.0, 1.0);
            mask.set(x as usize, y as usize, a);
        }
    }
    let rect = Rect {
        x: fx0 as usize,
        y: fy0 as usize,
        width: (fx1 - fx0) as usize,
        height: (fy1 - fy0) as usize,
    };
    let mut out = bg.clone();
    out.modify_linear(rect, transfer, |x, y, p| {
        let a = mask.get(x, y);
        if a <= 0.0 {
            return None;
        }
        let f = scaled.get((x as i64 - x0) as usize, (y as i64 - y0) as usize);
        Some([0, 1, 2].map(|c| a * f[c] + (1.0 - a) * p[c]))
    });
    Some((out, mask))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paste_partly_outside_keeps_the_rest() {
        let bg = Raster::from_linear_u8(&Rgb::filled(20, 10, [0.2; 3]), Transfer::Srgb);
        let fg = Rgb::filled(6, 6, [0.9, 0.1, 0.1]);
        let m = Plane::filled(6, 6, 1.0);
        let (out, mask) = paste(
            &bg,
            &fg,
            &m,
            Placement {
                center: [1.0, 5.0],
                scale: 1.0,
            },
            Transfer::Srgb,
        )
        .unwrap();
        assert_eq!(mask.get(0, 5), 1.0);
        assert_eq!(mask.get(10, 5), 0.0);
        let lin = out.to_linear(Transfer::Srgb);
        assert!(lin.get(0, 5)[0] > 0.8);
        let (Raster::Rgb8(a), Raster::Rgb8(b)) = (&out, &bg) else {
            panic!()
        };
        assert_eq!(a.get_pixel(15, 5), b.get_pixel(15, 5));
        // Wholly outside: nothing to paste.
        assert!(paste(
            &bg,
            &fg,
            &m,
            Placement {
                center: [-50.0, 5.0],
                scale: 1.0
            },
            Transfer::Srgb
        )
        .is_none());
    }

    #[test]
    fn blends_are_convex() {
        let f = Plane::filled(2, 1, 1.0);
        let b = Plane::filled(2, 1, 0.0);
        let m = Plane::from_vec(2, 1, vec![0.25, 1.0]).unwrap();
        assert_eq!(blend_plane(&f, &b, &m).data, vec![0.25, 1.0]);
    }
}
