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
use crate::shadow::{ShadowColumn, ShadowLayer};

use super::edit::LightEdit;

/// Display encoding: linear light to 8-bit sRGB through a table indexed by
/// `v` itself (no `powf` or `sqrt` per pixel). 16384 steps: near black,
/// where sRGB is steepest, one step is 0.2 of an 8-bit code.
#[derive(Clone)]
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
    /// The shading shown (refined when given, else Lambertian), grey;
    /// black outside the object (`a = 0`), where the background's shows.
    pub shading: Vec<[u8; 4]>,
    /// The Lambertian composite shading, grey; black outside the object.
    pub lambertian: Vec<[u8; 4]>,
}

/// One crop pixel of the live preview: the composite (RGBA8), and the grey
/// codes of the shading shown (refined when given, else Lambertian) and of
/// the Lambertian composite shading under the object. Shared by the display-resolution
/// [`preview`] and the pane-scale [`preview_scaled`], so both show the same
/// relighting.
struct Relighter<'a> {
    object: &'a ObjectAnalysis,
    l: crate::light::Light,
    /// `light`'s colours at unit luminance, once per pass (not per pixel).
    colors: crate::light::LightColors,
    harmonized: &'a Rgb,
    refined: Option<&'a Plane>,
    shading_gain: f32,
    white: bool,
    lut: &'a SrgbLut,
    /// What [`Self::at`] computes; the rest comes out black.
    want: PreviewLayers,
}

impl<'a> Relighter<'a> {
    fn new(
        object: &'a ObjectAnalysis,
        light: &'a LightEdit,
        harmonized: &'a Rgb,
        refined: Option<&'a Plane>,
        shading_gain: f32,
        lut: &'a SrgbLut,
        want: PreviewLayers,
    ) -> Self {
        Self {
            object,
            l: light.light(),
            colors: light.colors(),
            harmonized,
            refined,
            shading_gain,
            white: light.is_white(),
            lut,
            want,
        }
    }

    /// `(composite, shading grey, Lambertian grey)` of crop pixel `i`, each
    /// black when not wanted. Outside the object (`a = 0`) the composite is
    /// the crop's own pixel and both greys are black: the callers show the
    /// background's shading there.
    #[inline(always)]
    fn at(&self, i: usize) -> ([u8; 4], u8, u8) {
        let (object, l, lut, want) = (self.object, &self.l, self.lut, self.want);
        let a = object.mask.data[i];
        if a <= 0.0 {
            if !want.composite {
                return ([0, 0, 0, 255], 0, 0);
            }
            let p = object.image.data[i];
            let c = [lut.encode(p[0]), lut.encode(p[1]), lut.encode(p[2]), 255];
            return (c, 0, 0);
        }
        let sb = object.intrinsic.shading.data[i];
        let d = object.normals.data[i].dot(l.direction).max(0.0);
        let sl = a * (d + l.ambient) + (1.0 - a) * sb;
        let s = self.refined.map_or(sl, |r| r.data[i]);
        let composite = if want.composite {
            let t = if self.white {
                [1.0; 3]
            } else {
                crate::light::tint(self.colors, d, l.ambient)
            };
            let c = composite_tint(a, t, object.intrinsic.tint_at(i));
            let hc = self.harmonized.data[i];
            let p = [0, 1, 2].map(|k| hc[k] * s * c[k]);
            [lut.encode(p[0]), lut.encode(p[1]), lut.encode(p[2]), 255]
        } else {
            [0, 0, 0, 255]
        };
        let gl = if want.lambertian || (want.shading && self.refined.is_none()) {
            lut.encode(sl * self.shading_gain)
        } else {
            0
        };
        let g = match self.refined {
            Some(_) if want.shading => lut.encode(s * self.shading_gain),
            _ => gl,
        };
        (composite, g, gl)
    }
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
    let n = w * h;
    let mut composite = vec![[0u8, 0, 0, 255]; n];
    let mut shading = vec![[0u8, 0, 0, 255]; n];
    let mut lamb = vec![[0u8, 0, 0, 255]; n];
    let px = Relighter::new(
        object,
        light,
        harmonized,
        refined,
        shading_gain,
        lut,
        PreviewLayers::ALL,
    );
    composite
        .par_chunks_mut(w.max(1))
        .zip(shading.par_chunks_mut(w.max(1)))
        .zip(lamb.par_chunks_mut(w.max(1)))
        .enumerate()
        .for_each(|(y, ((crow, srow), lrow))| {
            for x in 0..w {
                let (c, g, gl) = px.at(y * w + x);
                crow[x] = c;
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

/// Which of the live preview's region images a pass computes: a drag frame
/// computes only what the panes on screen show (the 2x2 grid shows the
/// composite and the shading; the Lambertian and shadow images are for their
/// own panes), the display-resolution pass every one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PreviewLayers {
    pub composite: bool,
    /// The shading shown (refined or Lambertian), also the refined pane's.
    pub shading: bool,
    pub lambertian: bool,
    pub shadow: bool,
}

impl PreviewLayers {
    /// Every image.
    pub const ALL: Self = Self {
        composite: true,
        shading: true,
        lambertian: true,
        shadow: true,
    };

    /// No image.
    pub const NONE: Self = Self {
        composite: false,
        shading: false,
        lambertian: false,
        shadow: false,
    };

    /// Whether `self` computes every image `other` asks for.
    #[must_use]
    pub fn covers(self, other: Self) -> bool {
        (self.composite || !other.composite)
            && (self.shading || !other.shading)
            && (self.lambertian || !other.lambertian)
            && (self.shadow || !other.shadow)
    }
}

/// The live preview over a display `region` (the object's crop, and the
/// object's shadow now and on the last frame), ready to upload; an image is
/// `None` when the pass was not asked for it ([`PreviewLayers`]).
pub struct RegionImages {
    pub region: Rect,
    pub composite: Option<ColorImage>,
    /// The shading shown (refined or Lambertian) with the shadow.
    pub shading: Option<ColorImage>,
    pub lambertian: Option<ColorImage>,
    /// The shadow's multiplier on the background's shading, grey (white: none).
    pub shadow: Option<ColorImage>,
}

impl RegionImages {
    /// The images this pass computed.
    #[must_use]
    pub fn computed(&self) -> PreviewLayers {
        PreviewLayers {
            composite: self.composite.is_some(),
            shading: self.shading.is_some(),
            lambertian: self.lambertian.is_some(),
            shadow: self.shadow.is_some(),
        }
    }
}

/// Display background images the region is drawn over.
pub struct RegionBase<'a> {
    /// The background without the object (what lies outside the crop).
    pub composite: &'a ColorImage,
    /// The background's shading layer as displayed.
    pub shading: &'a ColorImage,
}

/// One output row of the region images a pass computes (`None`: not asked for).
struct Row<'a> {
    composite: Option<&'a mut [Color32]>,
    shading: Option<&'a mut [Color32]>,
    lambertian: Option<&'a mut [Color32]>,
    shadow: Option<&'a mut [Color32]>,
}

impl Row<'_> {
    /// The background's row as it is: its composite `c`, and its shading
    /// `s` in both shading images.
    fn copy_base(&mut self, c: &[Color32], s: &[Color32]) {
        if let Some(row) = self.composite.as_deref_mut() {
            row.copy_from_slice(c);
        }
        for row in [self.shading.as_deref_mut(), self.lambertian.as_deref_mut()]
            .into_iter()
            .flatten()
        {
            row.copy_from_slice(s);
        }
    }

    /// Pixel `r` of the background as it is (see [`Self::copy_base`]).
    #[inline]
    fn set_base(&mut self, r: usize, c: Color32, s: Color32) {
        if let Some(row) = self.composite.as_deref_mut() {
            row[r] = c;
        }
        for row in [self.shading.as_deref_mut(), self.lambertian.as_deref_mut()]
            .into_iter()
            .flatten()
        {
            row[r] = s;
        }
    }
}

/// The `h` rows of `width` pixels of an image, or `h` times `None` when
/// it is not computed.
fn split_rows(v: &mut Option<Vec<Color32>>, width: usize, h: usize) -> Vec<Option<&mut [Color32]>> {
    match v {
        Some(v) => v.chunks_mut(width).map(Some).collect(),
        None => (0..h).map(|_| None).collect(),
    }
}

/// The wanted [`RegionImages`] of `size` pixels over `region`, filled row
/// by row in parallel by `row(index, row)`; the composite and shading
/// images start black, the shadow white (no shadow).
fn fill_region(
    region: Rect,
    size: [usize; 2],
    want: PreviewLayers,
    row: impl Fn(usize, Row<'_>) + Sync,
) -> RegionImages {
    let (w, n) = (size[0].max(1), size[0] * size[1]);
    let image = |wanted: bool, fill: Color32| wanted.then(|| vec![fill; n]);
    let mut comp = image(want.composite, Color32::BLACK);
    let mut shading = image(want.shading, Color32::BLACK);
    let mut lamb = image(want.lambertian, Color32::BLACK);
    let mut shad = image(want.shadow, Color32::WHITE);
    let h = size[1];
    let rows: Vec<Row<'_>> = split_rows(&mut comp, w, h)
        .into_iter()
        .zip(split_rows(&mut shading, w, h))
        .zip(split_rows(&mut lamb, w, h))
        .zip(split_rows(&mut shad, w, h))
        .map(|(((composite, shading), lambertian), shadow)| Row {
            composite,
            shading,
            lambertian,
            shadow,
        })
        .collect();
    rows.into_par_iter()
        .enumerate()
        .for_each(|(y, r)| row(y, r));
    let image = |v: Option<Vec<Color32>>| v.map(|v| ColorImage::new(size, v));
    RegionImages {
        region,
        composite: image(comp),
        shading: image(shading),
        lambertian: image(lamb),
        shadow: image(shad),
    }
}

/// Builds every [`RegionImages`] image: under the object the preview's
/// pixels, everywhere else the background's (the crop's pixels outside the
/// object are the background's own: DESIGN §4's invariant), and the `shadow` darkening the
/// background's share `(1 - a)` of every pixel it reaches (display values
/// decoded, multiplied and re-encoded, as the export does in linear light).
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
    let span = |r: Rect, y: usize| -> Option<(usize, usize)> {
        if y < r.y || y >= r.y + r.height {
            return None;
        }
        let x0 = r.x.max(region.x);
        let x1 = (r.x + r.width).min(region.x + region.width);
        (x1 > x0).then_some((x0, x1))
    };
    let rgb = |p: [u8; 4]| Color32::from_rgb(p[0], p[1], p[2]);
    fill_region(
        region,
        [region.width, region.height],
        PreviewLayers::ALL,
        |ry, mut out| {
            let y = region.y + ry;
            // The background as it is ...
            let row = y * bw + region.x..y * bw + region.x + region.width;
            if let (Some(c), Some(s)) = (
                base.composite.pixels.get(row.clone()),
                base.shading.pixels.get(row),
            ) {
                out.copy_base(c, s);
            }
            // ... the relit object over it (outside the object, a = 0, the
            // background stays as it is) ...
            if let Some((x0, x1)) = span(crop, y) {
                for x in x0..x1 {
                    let (i, r) = ((y - crop.y) * crop.width + (x - crop.x), x - region.x);
                    if mask.data[i] > 0.0 {
                        if let Some(row) = out.composite.as_deref_mut() {
                            row[r] = rgb(px.composite[i]);
                        }
                        if let Some(row) = out.shading.as_deref_mut() {
                            row[r] = rgb(px.shading[i]);
                        }
                        if let Some(row) = out.lambertian.as_deref_mut() {
                            row[r] = rgb(px.lambertian[i]);
                        }
                    }
                }
            }
            // ... and the shadow on the background's share of each pixel.
            let Some(sh) = shadow else { return };
            let crop_span = span(crop, y);
            sh.for_each_in_row(y, region.x, region.x + region.width, |x, d| {
                let a = if crop_span.is_some_and(|(c0, c1)| x >= c0 && x < c1) {
                    mask.data[(y - crop.y) * crop.width + (x - crop.x)]
                } else {
                    0.0
                };
                darken(&mut out, x - region.x, d, a, &decode, lut);
            });
        },
    )
}

/// Applies the shadow's darkening `d` to the background's share `1 - a`
/// of pixel `r` of the row's images (composite, shading shown, Lambertian,
/// shadow), decoding and re-encoding the display codes as the export does
/// in linear light.
#[inline(always)]
fn darken(out: &mut Row<'_>, r: usize, d: [f32; 3], a: f32, decode: &[f32], lut: &SrgbLut) {
    if a >= 1.0 {
        return;
    }
    let scale = |v: u8, k: f32| lut.encode(decode[v as usize] * k);
    let f = d.map(|v| 1.0 - (1.0 - a) * v);
    let fl = crate::color::luminance(f);
    if let Some(row) = out.composite.as_deref_mut() {
        let c = row[r];
        row[r] = Color32::from_rgb(scale(c.r(), f[0]), scale(c.g(), f[1]), scale(c.b(), f[2]));
    }
    for row in [out.shading.as_deref_mut(), out.lambertian.as_deref_mut()]
        .into_iter()
        .flatten()
    {
        row[r] = Color32::from_gray(scale(row[r].r(), fl));
    }
    if let Some(row) = out.shadow.as_deref_mut() {
        row[r] = Color32::from_gray(lut.encode(fl));
    }
}

/// What the pane-scale preview relights: the placed object's analysis, the
/// light, the cached harmonized albedo and the refined shading when current.
pub struct PreviewInputs<'a> {
    pub object: &'a ObjectAnalysis,
    pub light: &'a LightEdit,
    pub harmonized: &'a Rgb,
    pub refined: Option<&'a Plane>,
    pub shading_gain: f32,
}

/// The live preview over the display `region` at `scale` output pixels per
/// display pixel (0 < scale <= 1): what [`preview`] and [`preview_region`]
/// give, sampled at the nearest display pixel of each output pixel. While
/// the light is dragged the panes show the display images at a fraction of
/// their resolution (a 2x2 grid in a 1440x900 window: about 0.4), so
/// computing, encoding and uploading every display pixel is wasted; at rest
/// the editor redraws at display resolution. The images are
/// `ceil(region * scale)` pixels.
#[must_use]
pub fn preview_scaled(
    region: Rect,
    scale: f32,
    inputs: &PreviewInputs<'_>,
    base: &RegionBase<'_>,
    shadow: Option<&ShadowLayer>,
    lut: &SrgbLut,
    want: PreviewLayers,
) -> RegionImages {
    let decode = crate::color::Transfer::Srgb.lut_u8();
    let scale = if scale.is_finite() {
        scale.clamp(1e-3, 1.0)
    } else {
        1.0
    };
    let ow = ((region.width as f32 * scale).ceil() as usize).clamp(1, region.width.max(1));
    let oh = ((region.height as f32 * scale).ceil() as usize).clamp(1, region.height.max(1));
    let (sx, sy) = (
        region.width as f32 / ow as f32,
        region.height as f32 / oh as f32,
    );
    let object = inputs.object;
    let crop = object.rect;
    // The display column of each output column (nearest sample), its
    // column in the crop and its shadow grid columns when it has them.
    let cols: Vec<(usize, Option<usize>, Option<ShadowColumn>)> = (0..ow)
        .map(|o| {
            let x =
                region.x + (((o as f32 + 0.5) * sx) as usize).min(region.width.saturating_sub(1));
            let in_crop = (x >= crop.x && x < crop.x + crop.width).then(|| x - crop.x);
            (x, in_crop, shadow.and_then(|sh| sh.column(x)))
        })
        .collect();
    let relight = Relighter::new(
        object,
        inputs.light,
        inputs.harmonized,
        inputs.refined,
        inputs.shading_gain,
        lut,
        want,
    );
    let bw = base.composite.width();
    fill_region(region, [ow, oh], want, |oy, mut out| {
        let y = region.y + (((oy as f32 + 0.5) * sy) as usize).min(region.height.saturating_sub(1));
        // The crop's row, when this row crosses it.
        let crop_row = (y >= crop.y && y < crop.y + crop.height).then(|| (y - crop.y) * crop.width);
        let shadow_row = shadow.and_then(|sh| sh.row(y));
        for (o, &(x, cx, sc)) in cols.iter().enumerate() {
            let j = y * bw + x;
            if let (Some(&c), Some(&s)) = (base.composite.pixels.get(j), base.shading.pixels.get(j))
            {
                out.set_base(o, c, s);
            }
            let mut a = 0.0;
            if let (Some(row0), Some(cx)) = (crop_row, cx) {
                let i = row0 + cx;
                a = object.mask.data[i];
                // Outside the object the background stays as it is (most of
                // a crop, whose margin is half the object's size a side).
                if a > 0.0 {
                    let (c, g, gl) = relight.at(i);
                    if let Some(row) = out.composite.as_deref_mut() {
                        row[o] = Color32::from_rgb(c[0], c[1], c[2]);
                    }
                    if let Some(row) = out.shading.as_deref_mut() {
                        row[o] = Color32::from_gray(g);
                    }
                    if let Some(row) = out.lambertian.as_deref_mut() {
                        row[o] = Color32::from_gray(gl);
                    }
                }
            }
            if let (Some(r), Some(sc)) = (&shadow_row, sc) {
                if let Some(d) = r.at_column(sc) {
                    darken(&mut out, o, d, a, &decode, lut);
                }
            }
        }
    })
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

    /// At scale 1 the pane-scale preview is the display one; at 0.5 each
    /// output pixel is the display preview's pixel it samples.
    #[test]
    fn the_pane_scale_preview_samples_the_display_one() {
        let object = small_object();
        let light = LightEdit::from_light(&crate::light::Light::new(
            Vec3::new(0.5, 0.3, 0.8),
            0.9,
            0.2,
        ));
        let (alb, _) = AlbedoControls::default().albedo(&StatisticsHarmonizer, &object);
        let lut = SrgbLut::default();
        let r = object.rect;
        let (bw, bh) = (r.x + r.width + 10, r.y + r.height + 7);
        let base_c = ColorImage::new(
            [bw, bh],
            (0..bw * bh)
                .map(|i| Color32::from_gray((i % 251) as u8))
                .collect(),
        );
        let base_s = ColorImage::new([bw, bh], vec![Color32::from_gray(90); bw * bh]);
        let base = RegionBase {
            composite: &base_c,
            shading: &base_s,
        };
        let region = Rect {
            x: r.x.saturating_sub(3),
            y: r.y,
            width: r.width + 8,
            height: r.height + 5,
        };
        let px = preview(&object, &light, &alb.harmonized, None, 1.0, &lut);
        let full = preview_region(region, &px, &object.mask, &base, None, &lut);
        let inputs = PreviewInputs {
            object: &object,
            light: &light,
            harmonized: &alb.harmonized,
            refined: None,
            shading_gain: 1.0,
        };
        let all = PreviewLayers::ALL;
        let same = preview_scaled(region, 1.0, &inputs, &base, None, &lut, all);
        assert!(same.composite == full.composite);
        assert!(same.shading == full.shading && same.lambertian == full.lambertian);
        let half = preview_scaled(region, 0.5, &inputs, &base, None, &lut, all);
        let (half, full) = (half.composite.unwrap(), full.composite.unwrap());
        let [ow, oh] = half.size;
        assert_eq!(
            [ow, oh],
            [region.width.div_ceil(2), region.height.div_ceil(2)]
        );
        let (sx, sy) = (
            region.width as f32 / ow as f32,
            region.height as f32 / oh as f32,
        );
        for oy in 0..oh {
            for ox in 0..ow {
                let x = ((ox as f32 + 0.5) * sx) as usize;
                let y = ((oy as f32 + 0.5) * sy) as usize;
                let want = full.pixels[y * region.width + x];
                assert_eq!(half.pixels[oy * ow + ox], want, "{ox},{oy}");
            }
        }
    }

    /// A pass asked for some images gives exactly those the full pass
    /// gives, shadow included, and none of the others.
    #[test]
    fn a_pass_computes_only_the_images_asked_for() {
        use crate::shadow::{cast, Caster, Ground, LightColors, ShadowSettings};
        let object = small_object();
        let light = LightEdit {
            color: [1.0, 0.9, 0.7],
            ..LightEdit::from_light(&crate::light::Light::new(
                Vec3::new(-0.6, 0.5, 0.6),
                0.9,
                0.2,
            ))
        };
        let r = object.rect;
        let (bw, bh) = (r.x + r.width + 40, r.y + r.height + 30);
        let base_c = ColorImage::new([bw, bh], vec![Color32::from_gray(140); bw * bh]);
        let base_s = ColorImage::new([bw, bh], vec![Color32::from_gray(100); bw * bh]);
        let base = RegionBase {
            composite: &base_c,
            shading: &base_s,
        };
        let caster = Caster::new(&object.mask, r).expect("the mask selects pixels");
        let shadow = cast(
            &caster,
            &Ground::assumed(),
            &light.light(),
            LightColors::default(),
            ShadowSettings::default(),
            (bw, bh),
            64,
        )
        .expect("the light casts a shadow");
        let region = Rect {
            x: 0,
            y: 0,
            width: bw,
            height: bh,
        };
        let inputs = PreviewInputs {
            object: &object,
            light: &light,
            harmonized: &object.intrinsic.albedo,
            refined: None,
            shading_gain: 1.0,
        };
        let lut = SrgbLut::default();
        let all = preview_scaled(
            region,
            0.6,
            &inputs,
            &base,
            Some(&shadow),
            &lut,
            PreviewLayers::ALL,
        );
        let grid = PreviewLayers {
            composite: true,
            shading: true,
            ..PreviewLayers::NONE
        };
        let some = preview_scaled(region, 0.6, &inputs, &base, Some(&shadow), &lut, grid);
        assert_eq!(some.computed(), grid);
        assert!(some.composite.is_some() && some.composite == all.composite);
        assert!(some.shading.is_some() && some.shading == all.shading);
        assert!(some.lambertian.is_none() && some.shadow.is_none());
        // The shadow darkened something (the comparison above is not vacuous).
        let shadow_img = all.shadow.expect("asked for");
        assert!(shadow_img.pixels.iter().any(|p| p.r() < 250));
        assert!(PreviewLayers::ALL.covers(grid) && !grid.covers(PreviewLayers::ALL));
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
