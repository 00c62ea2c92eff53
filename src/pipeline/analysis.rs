//! Analysis: the background's layers and light, and the object crop's
//! layers. Done once per input (and per placement in the editor); every
//! relight after it reuses the result.

use rayon::prelude::*;

use crate::buffer::{bounding_box, Normals, Plane, Rect, Rgb};
use crate::error::{Error, Result};
use crate::intrinsic::Intrinsic;
use crate::light::{
    fit_light_colors, match_light_scale, valid_pixels, Light, LightColors, LightFit,
};
use crate::raster::Raster;
use crate::resample::{fit_within, resize_normals, resize_plane, resize_rgb};

use super::{Options, Stages};

/// The steps of a scene or object analysis, in order, as reported to a
/// progress callback (a scene has no depth step, an object no light fit).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AnalysisStep {
    Decomposition,
    Normals,
    Depth,
    Light,
}

/// The progress callback of a caller that shows none and never stops early.
pub fn no_progress(_: AnalysisStep) -> Result<()> {
    Ok(())
}

/// The background's intrinsic layers, normals and fitted light, at `light_size`.
#[derive(Clone, Debug)]
pub struct SceneAnalysis {
    pub image: Rgb,
    pub intrinsic: Intrinsic,
    pub normals: Normals,
    /// Pixels that entered the light fit (1) or not (0).
    pub valid: Plane,
    /// The fit, or `None` when too few pixels were valid.
    pub fit: Option<LightFit>,
    /// The fitted light with the estimated colours, or [`Light::default`]
    /// when the fit failed.
    pub light: Light,
    /// The light's colours estimated from the background's RGB shading
    /// ([`scene_light_colors`]; white under the classical decomposition).
    pub colors: LightColors,
    /// Problems that did not stop the analysis, for the user.
    pub warnings: Vec<String>,
}

/// The background in linear light at the size its light is analysed at
/// (`opts.light_size` on the long side): the input of [`analyse_scene`].
#[must_use]
pub fn scene_image(background: &Raster, opts: &Options) -> Rgb {
    let full = background.to_linear(opts.transfer);
    let (w, h) = fit_within(full.width, full.height, opts.light_size);
    resize_rgb(&full, w, h)
}

/// Analyses a working-size linear background ([`scene_image`]) for its
/// light; `exclude` masks pixels out of the light fit. `progress(step)` is
/// called ahead of each step, so a front end can show progress and stop
/// early: an `Err` from it is returned as is ([`no_progress`] for none).
pub fn analyse_scene<E: From<Error>>(
    stages: &Stages,
    image: Rgb,
    exclude: Option<&Plane>,
    mut progress: impl FnMut(AnalysisStep) -> std::result::Result<(), E>,
) -> std::result::Result<SceneAnalysis, E> {
    progress(AnalysisStep::Decomposition)?;
    let intrinsic = stages.intrinsic.decompose(&image)?;
    progress(AnalysisStep::Normals)?;
    let normals = stages.normals.scene_normals(&image, &intrinsic.shading)?;
    progress(AnalysisStep::Light)?;
    let valid = valid_pixels(&image, exclude);
    let mut warnings = Vec::new();
    let (fit, light) = match stages
        .light
        .estimate(&image, &intrinsic.shading, &normals, &valid)
    {
        Ok(fit) => (Some(fit), fit.light),
        Err(e) => {
            warnings.push(format!("{e}; using the default light"));
            (None, Light::default())
        }
    };
    let colors = scene_light_colors(&intrinsic, &normals, &valid, &light);
    let light = light.with_colors(colors);
    Ok(SceneAnalysis {
        image,
        intrinsic,
        normals,
        valid,
        fit,
        light,
        colors,
        warnings,
    })
}

/// The colours of a decomposed scene's `light` from its RGB shading
/// ([`fit_light_colors`]); white when the decomposition has no colour.
///
/// Applied by default (`--light-color white` turns them off). Measured on
/// the held-out "select" renders, the shipped intrinsic network's colours
/// are no closer to the true light colours than white (median 11.5° vs
/// 11.6° for the directional term, 10.7° vs 9.9° ambient, under strongly
/// coloured lights) and cost the object 0.17 dB of PSNR; but on the shared
/// photographs white light leaves objects cold in warm scenes (the sunlit
/// `cone_chair`: the chair turns blue-grey), now that the albedo edit no
/// longer pulls the object's colour toward its surroundings, and the
/// estimate there is the sun's warm colour.
#[must_use]
pub fn scene_light_colors(
    intrinsic: &Intrinsic,
    normals: &Normals,
    valid: &Plane,
    light: &Light,
) -> LightColors {
    match &intrinsic.tint {
        Some(tint) => fit_light_colors(&intrinsic.shading, tint, normals, valid, light),
        None => LightColors::default(),
    }
}

/// The object's working crop and its mid-level layers.
#[derive(Clone, Debug)]
pub struct ObjectAnalysis {
    /// The region of the full composite the crop covers.
    pub rect: Rect,
    /// The crop at working resolution, linear RGB.
    pub image: Rgb,
    /// The soft object mask at working resolution.
    pub mask: Plane,
    pub intrinsic: Intrinsic,
    pub normals: Normals,
    pub depth: Plane,
}

impl ObjectAnalysis {
    /// A light fitted on the separately decomposed background expressed in
    /// this crop's shading units ([`match_light_scale`] over the object's
    /// surroundings: mask 0, valid pixels).
    #[must_use]
    pub fn matched_light(&self, light: &Light) -> Light {
        let valid = valid_pixels(&self.image, Some(&self.mask));
        match_light_scale(light, &self.normals, &self.intrinsic.shading, &valid)
    }
}

#[cfg(test)]
impl ObjectAnalysis {
    /// A test object: the whole crop, facing the camera (normals `+z`), depth 0.5.
    pub(crate) fn facing(image: Rgb, mask: Plane, intrinsic: Intrinsic) -> Self {
        let (w, h) = (mask.width, mask.height);
        Self {
            rect: Rect {
                x: 0,
                y: 0,
                width: w,
                height: h,
            },
            image,
            mask,
            intrinsic,
            normals: Normals::filled(w, h, glam::Vec3::Z),
            depth: Plane::filled(w, h, 0.5),
        }
    }

    /// A test object for the albedo harmonization: a red 12x8 object in a
    /// blue 24x16 room, flat grey shading (the classical case; set
    /// `intrinsic.tint` for RGB shading), facing the camera.
    pub(crate) fn red_in_blue_room() -> Self {
        let (w, h) = (24, 16);
        let mut mask = Plane::filled(w, h, 0.0);
        for y in 4..12 {
            for x in 6..18 {
                mask.set(x, y, 1.0);
            }
        }
        let albedo = Rgb::from_vec(
            w,
            h,
            mask.data
                .iter()
                .map(|&m| {
                    if m > 0.0 {
                        [0.7, 0.2, 0.2]
                    } else {
                        [0.2, 0.3, 0.7]
                    }
                })
                .collect(),
        )
        .expect("the size matches");
        let intrinsic = Intrinsic::grey(albedo.clone(), Plane::filled(w, h, 1.0));
        Self::facing(albedo, mask, intrinsic)
    }
}

/// The crop rectangle: the mask's bounding box plus [`crop_margin`] of it.
#[must_use]
pub fn object_rect(mask: &Plane, margin: f32) -> Option<Rect> {
    let bbox = bounding_box(mask, 0.0)?;
    let m = crop_margin(bbox.width, bbox.height, margin);
    Some(bbox.expanded(m, mask.width, mask.height))
}

/// The margin around a `width x height` box that an object crop adds:
/// `margin` of its long side, at least 16 px (it never shrinks as the box grows).
#[must_use]
pub fn crop_margin(width: usize, height: usize, margin: f32) -> usize {
    ((width.max(height) as f32 * margin) as usize).max(16)
}

/// The object's crop of a composite at working resolution, the input of
/// [`analyse_object`].
#[derive(Clone, Debug)]
pub struct ObjectCrop {
    /// The composite region ([`object_rect`]).
    pub rect: Rect,
    /// The crop, linear RGB, fitted within `opts.max_size`.
    pub image: Rgb,
    /// The soft mask at the crop's size, clamped to \[0, 1\].
    pub mask: Plane,
    /// Share of the crop's fine shading the analysis keeps on the object
    /// ([`Options::fine_shading`], [`crate::fine_shading::keep_on_albedo`]).
    pub fine_shading: Option<f32>,
}

/// The [`ObjectCrop`] of a composite and its full-size `mask` (which must
/// already have passed [`crate::decode::check_mask`]); `Err` when the mask
/// selects no pixel.
pub fn object_crop(composite: &Raster, mask: &Plane, opts: &Options) -> Result<ObjectCrop> {
    let rect = object_rect(mask, opts.margin)
        .ok_or_else(|| Error::Invalid("mask selects no pixel".into()))?;
    let (w, h) = fit_within(rect.width, rect.height, opts.max_size);
    let image = resize_rgb(&composite.linear_region(rect, opts.transfer), w, h);
    let mask = resize_plane(&mask.crop(rect), w, h).map(|a| a.clamp(0.0, 1.0));
    Ok(ObjectCrop {
        rect,
        image,
        mask,
        fine_shading: opts.fine_shading,
    })
}

impl ObjectCrop {
    /// The crop at a working size (long side at most `max_side`), for a
    /// quick first analysis that [`ObjectAnalysis::upsampled`] carries back
    /// to this crop; a copy when it already fits.
    #[must_use]
    pub fn shrunk(&self, max_side: usize) -> ObjectCrop {
        let (w, h) = fit_within(self.image.width, self.image.height, max_side);
        ObjectCrop {
            rect: self.rect,
            image: resize_rgb(&self.image, w, h),
            mask: resize_plane(&self.mask, w, h).map(|a| a.clamp(0.0, 1.0)),
            fine_shading: self.fine_shading,
        }
    }
}

impl ObjectAnalysis {
    /// This analysis of a working-size crop ([`ObjectCrop::shrunk`]) at the
    /// resolution of `crop`, the crop it was shrunk from: the crop's own
    /// image and mask; shading, its tint, normals and depth resized (they
    /// are smooth); and the albedo's detail restored from the full image,
    /// albedo x image / (working image resized), so albedo x shading gives
    /// back the image's texture as it did at working size.
    #[must_use]
    pub fn upsampled(self, crop: ObjectCrop) -> ObjectAnalysis {
        let (w, h) = (crop.image.width, crop.image.height);
        if (self.image.width, self.image.height) == (w, h) {
            return ObjectAnalysis {
                image: crop.image,
                mask: crop.mask,
                ..self
            };
        }
        // Dark pixels keep the resized albedo rather than amplifying noise.
        const EPS: f32 = 1e-3;
        let coarse = resize_rgb(&self.image, w, h);
        let mut albedo = resize_rgb(&self.intrinsic.albedo, w, h);
        albedo
            .data
            .par_iter_mut()
            .zip(&crop.image.data)
            .zip(&coarse.data)
            .for_each(|((a, fine), c)| {
                *a = [0, 1, 2].map(|k| (a[k] * (fine[k] + EPS) / (c[k] + EPS)).clamp(0.0, 1.0));
            });
        let intrinsic = Intrinsic {
            albedo,
            shading: resize_plane(&self.intrinsic.shading, w, h),
            tint: self.intrinsic.tint.as_ref().map(|t| resize_rgb(t, w, h)),
        };
        ObjectAnalysis {
            rect: self.rect,
            intrinsic,
            normals: resize_normals(&self.normals, w, h),
            depth: resize_plane(&self.depth, w, h),
            image: crop.image,
            mask: crop.mask,
        }
    }
}

/// Analyses an object crop (decomposition, normals, depth), calling
/// `progress(step)` ahead of each step like [`analyse_scene`].
pub fn analyse_object<E: From<Error>>(
    stages: &Stages,
    crop: ObjectCrop,
    mut progress: impl FnMut(AnalysisStep) -> std::result::Result<(), E>,
) -> std::result::Result<ObjectAnalysis, E> {
    let ObjectCrop {
        rect,
        image,
        mask,
        fine_shading,
    } = crop;
    progress(AnalysisStep::Decomposition)?;
    let mut intrinsic = stages.intrinsic.decompose(&image)?;
    progress(AnalysisStep::Normals)?;
    let normals = stages
        .normals
        .object_normals(&image, &intrinsic.shading, &mask)?;
    progress(AnalysisStep::Depth)?;
    let depth = stages.depth.depth(&image, &normals, &mask)?;
    // After normals and depth, which read the photo's own decomposition.
    let share = fine_shading.unwrap_or_else(|| crate::fine_shading::default_share(&intrinsic));
    crate::fine_shading::keep_on_albedo(&mut intrinsic, &mask, share);
    Ok(ObjectAnalysis {
        rect,
        image,
        mask,
        intrinsic,
        normals,
        depth,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    #[test]
    fn matched_light_scales_to_the_crops_surroundings() {
        let (w, h) = (40, 30);
        let mut mask = Plane::filled(w, h, 0.0);
        mask.set(20, 15, 1.0);
        let light = Light::new(Vec3::new(0.0, 0.5, 1.0), 0.6, 0.2);
        let predicted = Vec3::Z.dot(light.direction) + light.ambient;
        let shading = Plane::filled(w, h, 2.0 * predicted);
        let albedo = Rgb::filled(w, h, [0.4 / (2.0 * predicted); 3]);
        let object = ObjectAnalysis::facing(
            Rgb::filled(w, h, [0.4; 3]),
            mask,
            Intrinsic::grey(albedo, shading),
        );
        let scaled = object.matched_light(&light);
        assert!((scaled.strength() - 2.0 * light.strength()).abs() < 1e-4);
        // Nothing valid around the object (a black crop): unchanged.
        let dark = ObjectAnalysis {
            image: Rgb::filled(w, h, [0.0; 3]),
            ..object
        };
        assert_eq!(dark.matched_light(&light), light);
    }

    #[test]
    fn a_working_size_analysis_upsamples_to_the_full_crop() {
        // A lit sphere on a textured background: the full crop and its
        // analysis at a quarter of the size, carried back.
        let sc = crate::synthetic::scene(
            crate::synthetic::SceneKind::Sphere,
            160,
            120,
            Vec3::new(0.5, 0.5, 0.7).normalize(),
            0.2,
            3,
        );
        let opts = Options::default();
        let raster = crate::raster::Raster::from_linear_u8(&sc.image, opts.transfer);
        let full = object_crop(&raster, &sc.mask, &opts).expect("crop");
        let small = full.shrunk(40);
        assert!(small.image.width.max(small.image.height) <= 40);
        assert_eq!(small.rect, full.rect);
        let stages = Stages::default();
        let quick = analyse_object(&stages, small, no_progress)
            .expect("analysis")
            .upsampled(full.clone());
        let (w, h) = (full.image.width, full.image.height);
        assert_eq!((quick.mask.width, quick.mask.height), (w, h));
        assert_eq!(quick.image.data, full.image.data);
        assert_eq!(quick.mask.data, full.mask.data);
        assert_eq!((quick.normals.width, quick.normals.height), (w, h));
        assert_eq!((quick.depth.width, quick.depth.height), (w, h));
        assert_eq!(
            (quick.intrinsic.albedo.width, quick.intrinsic.albedo.height),
            (w, h)
        );
        assert!(quick
            .normals
            .data
            .iter()
            .all(|n| (n.length() - 1.0).abs() < 1e-3));
        assert!(quick
            .intrinsic
            .albedo
            .data
            .iter()
            .flatten()
            .all(|v| (0.0..=1.0).contains(v)));
        // The albedo keeps the full image's detail: albedo x shading is closer
        // to the full image than the plainly resized albedo's product is.
        let err = |albedo: &Rgb| -> f32 {
            albedo
                .data
                .iter()
                .zip(&quick.intrinsic.shading.data)
                .zip(&full.image.data)
                .map(|((a, &s), p)| (0..3).map(|k| (a[k] * s - p[k]).abs()).sum::<f32>())
                .sum()
        };
        let small_again = full.shrunk(40);
        let plain = analyse_object(&stages, small_again, no_progress).expect("analysis");
        let resized = resize_rgb(&plain.intrinsic.albedo, w, h);
        assert!(err(&quick.intrinsic.albedo) < 0.8 * err(&resized));
        // At the same size it is the analysis itself.
        let same = full.shrunk(10_000);
        assert_eq!(same.image.data, full.image.data);
    }

    #[test]
    fn a_progress_error_stops_the_analysis_before_the_step() {
        let img = Rgb::filled(16, 16, [0.5; 3]);
        let mut seen = Vec::new();
        let r = analyse_scene(&Stages::default(), img, None, |s| {
            seen.push(s);
            if s == AnalysisStep::Normals {
                Err(Error::Invalid("stop".into()))
            } else {
                Ok(())
            }
        });
        assert!(r.is_err());
        assert_eq!(seen, [AnalysisStep::Decomposition, AnalysisStep::Normals]);
    }
}
