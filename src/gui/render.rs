//! The editor's relighting steps, shared by the live preview and the
//! export so both show the same thing: the library's [`crate::pipeline::relight`]
//! split in its slow part (the albedo edit, cached) and its fast part
//! (Lambertian shading and recombination, redone on every drag frame). The
//! maths is the library's ([`crate::pipeline::recombine_relit`],
//! [`crate::pipeline::auto_albedo_edit`], [`crate::shading::composite_tint`]);
//! here are the caching split and the display encoding.

use eframe::egui::{Color32, ColorImage};
use rayon::prelude::*;

use crate::buffer::{Plane, Rect, Rgb};
use crate::compose::blend_rgb;
use crate::harmonize::{apply_edit_image, AlbedoEdit};
use crate::pipeline::{
    auto_albedo_edit, check_refined, recombine_relit, ObjectAnalysis, Relit, StatisticsHarmonizer,
};
use crate::reshade::{ReshadeInput, Reshader};
use crate::shading::{composite_tint, lambertian_composite};
use crate::shadow::ShadowLayer;

use super::edit::{AlbedoControls, LightEdit};

/// The albedo side of a relight: the automatic estimate, the edit applied,
/// the edited object albedo and the harmonized composite albedo.
#[derive(Clone, Debug)]
pub struct AlbedoResult {
    /// The automatic estimate (before the hand adjustments).
    pub estimate: AlbedoEdit,
    /// The edit applied.
    pub edit: AlbedoEdit,
    /// `edit(A)` over the whole crop.
    pub edited: Rgb,
    /// `a edit(A) + (1 - a) A`.
    pub harmonized: Rgb,
}

/// Estimates and applies the albedo edit for `controls` (the slow part, ~60 ms/MP).
#[must_use]
pub fn albedo(object: &ObjectAnalysis, controls: &AlbedoControls) -> AlbedoResult {
    let a = &object.intrinsic.albedo;
    // The statistics harmonizer never fails.
    let estimate =
        auto_albedo_edit(&StatisticsHarmonizer, object, controls.auto_strength).unwrap_or_default();
    let edit = controls.resolve(&estimate);
    let edited = apply_edit_image(a, &edit);
    let harmonized = blend_rgb(&edited, a, &object.mask);
    AlbedoResult {
        estimate,
        edit,
        edited,
        harmonized,
    }
}

/// The albedo side for a given edit (the export applies the edit the editor
/// shows instead of re-estimating it at full resolution).
#[must_use]
pub fn albedo_with_edit(object: &ObjectAnalysis, edit: &AlbedoEdit) -> AlbedoResult {
    let a = &object.intrinsic.albedo;
    let edited = apply_edit_image(a, edit);
    let harmonized = blend_rgb(&edited, a, &object.mask);
    AlbedoResult {
        estimate: *edit,
        edit: *edit,
        edited,
        harmonized,
    }
}

/// The composite's Lambertian shading `S~c` for `light`.
#[must_use]
pub fn lambertian(object: &ObjectAnalysis, light: &LightEdit) -> Plane {
    lambertian_composite(
        &object.normals,
        &light.light(),
        &object.mask,
        &object.intrinsic.shading,
    )
}

/// Runs `reshader` on the Lambertian composite (the network's channels) for a
/// light that is estimated or the user's (`origin`).
pub fn reshade(
    reshader: &dyn Reshader,
    object: &ObjectAnalysis,
    lambertian: &Plane,
    origin: crate::light::LightOrigin,
) -> crate::Result<Plane> {
    let rgb = crate::compose::recombine(&object.intrinsic.albedo, lambertian);
    let refined = reshader.reshade(&ReshadeInput {
        mask: &object.mask,
        rgb: &rgb,
        lambertian,
        normals: &object.normals,
        depth: &object.depth,
        origin,
    })?;
    check_refined(reshader.name(), &refined, lambertian)?;
    Ok(refined)
}

/// The full [`Relit`] (as `pipeline::relight` returns it) for a refined
/// shading and the albedo side: [`recombine_relit`]. Used by the export.
#[must_use]
pub fn relit(
    object: &ObjectAnalysis,
    light: &LightEdit,
    lambertian: Plane,
    refined: Plane,
    albedo: &AlbedoResult,
) -> Relit {
    recombine_relit(
        object,
        &light.light(),
        lambertian,
        refined,
        albedo.edit,
        &albedo.edited,
        albedo.harmonized.clone(),
    )
}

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
        crate::pipeline::analyse_object(
            &Stages::default(),
            &raster,
            &sc.mask,
            &crate::pipeline::Options {
                max_size: 512,
                ..Default::default()
            },
        )
        .unwrap()
    }
}

#[cfg(test)]
mod tests {
    use super::tests_support::small_object;
    use super::*;
    use crate::color::Transfer;
    use crate::pipeline::{relight, AlbedoMode, Stages};
    use glam::Vec3;

    #[test]
    fn export_path_equals_the_library_for_white_light() {
        let object = small_object();
        let controls = AlbedoControls::default();
        let light = LightEdit::from_light(&crate::light::Light::new(
            Vec3::new(-0.6, 0.3, 0.7),
            1.3,
            0.15,
        ));
        let alb = albedo(&object, &controls);
        let lam = lambertian(&object, &light);
        let refined = reshade(
            &crate::reshade::NoReshade,
            &object,
            &lam,
            crate::light::LightOrigin::Set,
        )
        .unwrap();
        let ours = relit(&object, &light, lam, refined, &alb);
        let lib = relight(
            &Stages::default(),
            &object,
            &light.light(),
            crate::light::LightOrigin::Set,
            AlbedoMode::Manual(alb.edit),
        )
        .unwrap();
        for (a, b) in ours.result.data.iter().zip(&lib.result.data) {
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() < 1e-5, "{a:?} {b:?}");
            }
        }
        for (a, b) in ours.ratio.data.iter().zip(&lib.ratio.data) {
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() < 1e-4);
            }
        }
    }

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
        let alb = albedo(&object, &AlbedoControls::default());
        let lam = lambertian(&object, &light);
        let r = relit(&object, &light, lam.clone(), lam, &alb);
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
