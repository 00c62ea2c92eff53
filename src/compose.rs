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
    let all = Rect {
        x: 0,
        y: 0,
        width: bg.width(),
        height: bg.height(),
    };
    let footprint = clipped_footprint(bg, fg, placement)?;
    Some(paste_in(
        bg, all, footprint, fg, fg_mask, placement, transfer,
    ))
}

/// [`paste`] limited to the object's footprint grown by `pad(width, height)`
/// of that footprint's clipped size (clipped to `bg`): the same composite and
/// mask pixels there, without copying the rest of the background (the
/// editor's object crop never looks further). Returns them and the region.
#[must_use]
pub fn paste_around(
    bg: &Raster,
    fg: &Rgb,
    fg_mask: &Plane,
    placement: Placement,
    transfer: Transfer,
    pad: impl FnOnce(usize, usize) -> usize,
) -> Option<(Raster, Plane, Rect)> {
    let footprint = clipped_footprint(bg, fg, placement)?;
    let region = footprint.expanded(
        pad(footprint.width, footprint.height),
        bg.width(),
        bg.height(),
    );
    let (out, mask) = paste_in(bg, region, footprint, fg, fg_mask, placement, transfer);
    Some((out, mask, region))
}

/// The part of `bg` the placed object covers, `None` when it is wholly outside.
fn clipped_footprint(bg: &Raster, fg: &Rgb, placement: Placement) -> Option<Rect> {
    let (x0, y0, w, h) = placement.footprint(fg.width, fg.height);
    let fx0 = x0.max(0);
    let fy0 = y0.max(0);
    let fx1 = (x0 + w as i64).min(bg.width() as i64);
    let fy1 = (y0 + h as i64).min(bg.height() as i64);
    (fx1 > fx0 && fy1 > fy0).then(|| Rect {
        x: fx0 as usize,
        y: fy0 as usize,
        width: (fx1 - fx0) as usize,
        height: (fy1 - fy0) as usize,
    })
}

/// The composite and mask of `region` (which holds `footprint`, the clipped
/// footprint), in `region`'s coordinates.
fn paste_in(
    bg: &Raster,
    region: Rect,
    footprint: Rect,
    fg: &Rgb,
    fg_mask: &Plane,
    placement: Placement,
    transfer: Transfer,
) -> (Raster, Plane) {
    let (x0, y0, w, h) = placement.footprint(fg.width, fg.height);
    let scaled = resize_rgb(fg, w, h);
    let scaled_mask = resize_plane(fg_mask, w, h);
    let (rx, ry) = (region.x, region.y);
    // The footprint in the region's coordinates, and a region pixel's
    // position in the scaled object (inside the footprint, never negative).
    let local = Rect {
        x: footprint.x - rx,
        y: footprint.y - ry,
        ..footprint
    };
    let src = |x: usize, y: usize| {
        (
            ((x + rx) as i64 - x0) as usize,
            ((y + ry) as i64 - y0) as usize,
        )
    };
    let mut mask = Plane::filled(region.width, region.height, 0.0);
    for y in local.y..local.y + local.height {
        for x in local.x..local.x + local.width {
            let (sx, sy) = src(x, y);
            mask.set(x, y, scaled_mask.get(sx, sy).clamp(0.0, 1.0));
        }
    }
    let mut out = bg.crop(region);
    out.modify_linear(local, transfer, |x, y, p| {
        let a = mask.get(x, y);
        if a <= 0.0 {
            return None;
        }
        let (sx, sy) = src(x, y);
        let f = scaled.get(sx, sy);
        Some([0, 1, 2].map(|c| a * f[c] + (1.0 - a) * p[c]))
    });
    (out, mask)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paste_around_is_the_paste_near_the_object() {
        let px = |w: usize, h: usize| (0..w * h).map(move |i| (i % w, i / w));
        let bg_rgb = px(60, 40).map(|(x, y)| [x as f32 / 60.0, y as f32 / 40.0, 0.3]);
        let bg = Raster::from_linear_u8(
            &Rgb::from_vec(60, 40, bg_rgb.collect()).unwrap(),
            Transfer::Srgb,
        );
        let fg_rgb = px(9, 7).map(|(x, _)| [0.9, 0.1 * x as f32, 0.5]);
        let fg = Rgb::from_vec(9, 7, fg_rgb.collect()).unwrap();
        let m_data = px(9, 7).map(|(x, y)| if (x + y) % 3 == 0 { 0.5 } else { 1.0 });
        let m = Plane::from_vec(9, 7, m_data.collect()).unwrap();
        // Inside, partly outside on each side, and scaled.
        for (center, scale) in [([30.3, 20.6], 1.0), ([1.5, 2.0], 1.7), ([58.0, 39.0], 0.8)] {
            let p = Placement { center, scale };
            let (full, full_mask) = paste(&bg, &fg, &m, p, Transfer::Srgb).unwrap();
            let (part, mask, region) =
                paste_around(&bg, &fg, &m, p, Transfer::Srgb, |w, h| w.max(h) / 2 + 3).unwrap();
            assert_eq!((part.width(), part.height()), (region.width, region.height));
            assert_eq!(mask.data, full_mask.crop(region).data);
            let (Raster::Rgb8(a), Raster::Rgb8(b)) = (&part, &full.crop(region)) else {
                panic!("8-bit");
            };
            assert_eq!(a, b, "at {center:?}");
        }
        let away = Placement {
            center: [500.0, 20.0],
            scale: 1.0,
        };
        assert!(paste_around(&bg, &fg, &m, away, Transfer::Srgb, |_, _| 4).is_none());
    }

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
