//! The editor's display side of relighting: the display encoding and the
//! per-frame live preview (Lambertian shading and recombination for the
//! dragged light, at the crop's display size, in one pass). Every other
//! step (albedo edit, re-shading, the full [`crate::pipeline::Relit`] of an
//! export) is the library's ([`crate::pipeline::relight`](mod@crate::pipeline::relight)).

use eframe::egui::{Color32, ColorImage};
use rayon::prelude::*;

use crate::buffer::{Plane, Rect, Rgb};
use crate::pipeline::ObjectAnalysis;
use crate::shading::composite_tint;
use crate::shadow::ShadowLayer;

use super::edit::LightEdit;

/// Display encoding: linear light to 8-bit sRGB through a table indexed by
/// `v` itself (no `powf` or `sqrt` per pixel). 16384 steps: near black,
/// where sRGB is steepest, one step is 0.2 of an 8-bit code.
pub struct SrgbLut {
    table: Vec<u8>,
}

impl Default for SrgbLut {
    fn default() -> Self {
        const N: usize = 16384;
        let table = (0..N)
            .map(|i| {
                let v = i as f32 / (N - 1) as f32;
                crate::color::encode_u8(crate::color::Transfer::Srgb, v)
            })
            .collect();
        Self { table }
    }
}

impl SrgbLut {
    /// The 8-bit sRGB code of linear `v` (clamped to \[0,1\]).
    #[inline]
    #[must_use]
    pub fn encode(&self, v: f32) -> u8 {
        let i = (v.clamp(0.0, 1.0) * (self.table.len() - 1) as f32 + 0.5) as usize;
        self.table[i.min(self.table.len() - 1)]
    }
}

/// What the live preview writes for one frame, each `rect`-sized and row-major,
/// as RGBA8 (`[r, g, b, 255]`).
pub struct PreviewPixels {
    pub rect: Rect,
    /// The composite (object relit, surroundings as they were).
    pub composite: Vec<[u8; 4]>,
    /// The shading shown (refined when given, else Lambertian), grey.
    pub shading: Vec<[u8; 4]>,
    /// The Lambertian composite shading, grey.
    pub lambertian: Vec<[u8; 4]>,
}

/// The per-frame fast path: Lambertian shading for `light`, the given
/// `refined` shading (or the Lambertian one), times the cached harmonized
/// albedo, encoded for display, in one pass over the crop. `shading_gain`
/// maps shading to display brightness. Pixels outside the object
/// (`a = 0`) come out as the crop's own pixels.
#[must_use]
pub fn preview(
    object: &ObjectAnalysis,
    light: &LightEdit,
    harmonized: &Rgb,
    refined: Option<&Plane>,
    shading_gain: f32,
    lut: &SrgbLut,
) -> PreviewPixels {
    let (w, h) = (object.mask.width, object.mask.height);
    let l = light.light();
    let ld = l.direction;
    let n = w * h;
    let mut composite = vec![[0u8, 0, 0, 255]; n];
    let mut shading = vec![[0u8, 0, 0, 255]; n];
    let mut lamb = vec![[0u8, 0, 0, 255]; n];
    let white = light.is_white();
    composite
        .par_chunks_mut(w.max(1))
        .zip(shading.par_chunks_mut(w.max(1)))
        .zip(lamb.par_chunks_mut(w.max(1)))
        .enumerate()
        .for_each(|(y, ((crow, srow), lrow))| {
            for x in 0..w {
                let i = y * w + x;
                let a = object.mask.data[i];
                let sb = object.intrinsic.shading.data[i];
                let d = object.normals.data[i].dot(ld).max(0.0);
                let sl = a * (d + l.ambient) + (1.0 - a) * sb;
                let s = refined.map_or(sl, |r| r.data[i]);
                let px = if a <= 0.0 {
                    object.image.data[i]
                } else {
                    let t = if white {
                        [1.0; 3]
                    } else {
                        light.tint(d, l.ambient)
                    };
                    let c = composite_tint(a, t, object.intrinsic.tint_at(i));
                    let hc = harmonized.data[i];
                    [0, 1, 2].map(|k| hc[k] * s * c[k])
                };
                crow[x] = [lut.encode(px[0]), lut.encode(px[1]), lut.encode(px[2]), 255];
                let gl = lut.encode(sl * shading_gain);
                let g = if refined.is_some() {
                    lut.encode(s * shading_gain)
                } else {
                    gl
                };
                srow[x] = [g, g, g, 255];
                lrow[x] = [gl, gl, gl, 255];
            }
        });
    PreviewPixels {
        rect: object.rect,
        composite,
        shading,
        lambertian: lamb,
    }
}

/// The live preview over a display `region` (the object's crop, and the
/// object's shadow now and on the last frame), ready to upload.
pub struct RegionImages {
    pub region: Rect,
    pub composite: ColorImage,
    /// The shading shown (refined or Lambertian) with the shadow.
    pub shading: ColorImage,
    pub lambertian: ColorImage,
    /// The shadow's multiplier on the background's shading, grey (white: none).
    pub shadow: ColorImage,
}

/// Display background images the region is drawn over.
pub struct RegionBase<'a> {
    /// The background without the object (what lies outside the crop).
    pub composite: &'a ColorImage,
    /// The background's shading layer as displayed.
    pub shading: &'a ColorImage,
}

/// Builds the [`RegionImages`]: inside the crop the preview's pixels (its
/// shading only under the object, the background's layer around it),
/// elsewhere the background's, and the `shadow` darkening the background's
/// share `(1 - a)` of every pixel it reaches (display values decoded,
/// multiplied and re-encoded, as the export does in linear light).
#[must_use]
pub fn preview_region(
    region: Rect,
    px: &PreviewPixels,
    mask: &Plane,
    base: &RegionBase<'_>,
    shadow: Option<&ShadowLayer>,
    lut: &SrgbLut,
) -> RegionImages {
    let decode = crate::color::Transfer::Srgb.lut_u8();
    let crop = px.rect;
    let bw = base.composite.width();
    let n = region.width * region.height;
    let mut comp = vec![Color32::BLACK; n];
    let mut shading = vec![Color32::BLACK; n];
    let mut lamb = vec![Color32::BLACK; n];
    let mut shad = vec![Color32::WHITE; n];
    let w = region.width.max(1);
    let span = |r: Rect, y: usize| -> Option<(usize, usize)> {
        if y < r.y || y >= r.y + r.height {
            return None;
        }
        let x0 = r.x.max(region.x);
        let x1 = (r.x + r.width).min(region.x + region.width);
        (x1 > x0).then_some((x0, x1))
    };
    let rgb = |p: [u8; 4]| Color32::from_rgb(p[0], p[1], p[2]);
    comp.par_chunks_mut(w)
        .zip(shading.par_chunks_mut(w))
        .zip(lamb.par_chunks_mut(w))
        .zip(shad.par_chunks_mut(w))
        .enumerate()
        .for_each(|(ry, (((crow, srow), lrow), hrow))| {
            let y = region.y + ry;
            // The background as it is ...
            let row = y * bw + region.x..y * bw + region.x + region.width;
            if let (Some(c), Some(s)) = (
                base.composite.pixels.get(row.clone()),
                base.shading.pixels.get(row),
            ) {
                crow.copy_from_slice(c);
                srow.copy_from_slice(s);
                lrow.copy_from_slice(s);
            }
            // ... the relit crop over it (its shading only under the object) ...
            if let Some((x0, x1)) = span(crop, y) {
                for x in x0..x1 {
                    let (i, r) = ((y - crop.y) * crop.width + (x - crop.x), x - region.x);
                    crow[r] = rgb(px.composite[i]);
                    if mask.data[i] > 0.0 {
                        srow[r] = rgb(px.shading[i]);
                        lrow[r] = rgb(px.lambertian[i]);
                    }
                }
            }
            // ... and the shadow on the background's share of each pixel.
            let Some(sh) = shadow else { return };
            let scale = |v: u8, k: f32| lut.encode(decode[v as usize] * k);
            let crop_span = span(crop, y);
            sh.for_each_in_row(y, region.x, region.x + region.width, |x, d| {
                let a = if crop_span.is_some_and(|(c0, c1)| x >= c0 && x < c1) {
                    mask.data[(y - crop.y) * crop.width + (x - crop.x)]
                } else {
                    0.0
                };
                if a >= 1.0 {
                    return;
                }
                let r = x - region.x;
                let f = d.map(|v| 1.0 - (1.0 - a) * v);
                let fl = crate::color::luminance(f);
                let c = crow[r];
                crow[r] =
                    Color32::from_rgb(scale(c.r(), f[0]), scale(c.g(), f[1]), scale(c.b(), f[2]));
                srow[r] = Color32::from_gray(scale(srow[r].r(), fl));
                lrow[r] = Color32::from_gray(scale(lrow[r].r(), fl));
                hrow[r] = Color32::from_gray(lut.encode(fl));
            });
        });
    let size = [region.width, region.height];
    RegionImages {
        region,
        composite: ColorImage::new(size, comp),
        shading: ColorImage::new(size, shading),
        lambertian: ColorImage::new(size, lamb),
        shadow: ColorImage::new(size, shad),
    }
}

#[cfg(test)]
pub(crate) mod tests_support {
    use crate::color::Transfer;
    use crate::pipeline::{ObjectAnalysis, Stages};
    use glam::Vec3;

    /// A small analysed sphere object for unit tests.
    #[must_use]
    pub(crate) fn small_object() -> ObjectAnalysis {
        let sc = crate::synthetic::scene(
            crate::synthetic::SceneKind::Sphere,
            96,
            72,
            Vec3::new(0.5, 0.5, 0.7),
            0.2,
            3,
        );
        let raster = crate::raster::Raster::from_linear_u8(
            &sc.image.map(|p| p.map(|v| v.min(1.0))),
            Transfer::Srgb,
        );
        let opts = crate::pipeline::Options {
            max_size: 512,
            ..Default::default()
        };
        let crop = crate::pipeline::object_crop(&raster, &sc.mask, &opts).unwrap();
        crate::pipeline::analyse_object(&Stages::default(), crop, crate::pipeline::no_progress)
            .unwrap()
    }
}

#[cfg(test)]
mod tests {
    use super::tests_support::small_object;
    use super::*;
    use crate::color::Transfer;
    use crate::edit::AlbedoControls;
    use crate::harmonize::StatisticsHarmonizer;
    use crate::pipeline::{lambertian, recombine_relit};
    use glam::Vec3;

    #[test]
    fn preview_shows_the_relit_result() {
        let object = small_object();
        let light = LightEdit {
            color: [1.0, 0.8, 0.6],
            ..LightEdit::from_light(&crate::light::Light::new(
                Vec3::new(0.6, 0.2, 0.7),
                1.0,
                0.2,
            ))
        };
        let (alb, _) = AlbedoControls::default().albedo(&StatisticsHarmonizer, &object);
        let lam = lambertian(&object, &light.light());
        let r = recombine_relit(&object, &light.light(), lam.clone(), lam, &alb);
        let lut = SrgbLut::default();
        let p = preview(&object, &light, &alb.harmonized, None, 1.0, &lut);
        for (i, px) in p.composite.iter().enumerate() {
            let want = if object.mask.data[i] <= 0.0 {
                object.image.data[i]
            } else {
                r.result.data[i]
            };
            for k in 0..3 {
                let exact = crate::color::encode_u8(Transfer::Srgb, want[k]);
                assert!((i32::from(px[k]) - i32::from(exact)).abs() <= 1, "{i} {k}");
            }
        }
    }

    #[test]
    fn lut_matches_exact_encoding() {
        let lut = SrgbLut::default();
        for i in 0..=1000 {
            let v = i as f32 / 1000.0;
            let exact = crate::color::encode_u8(Transfer::Srgb, v);
            assert!(
                (i32::from(lut.encode(v)) - i32::from(exact)).abs() <= 1,
                "{v}"
            );
        }
        assert_eq!(lut.encode(f32::NAN), lut.encode(0.0));
        assert_eq!(lut.encode(5.0), 255);
    }
}
