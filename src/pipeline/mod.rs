//! The stages in order (DESIGN §2), in three parts: [`analysis`] of the
//! background (decomposition, normals, light fit) and of the object crop
//! (decomposition, normals, depth); [`relight`](mod@relight) of the analysed
//! object (albedo edit, Lambertian shading, re-shading, recombination,
//! shadow, full-resolution output); and the [`layers`] export. Analysis is
//! separate from relighting so an interactive front end analyses once and
//! relights on every edit; [`harmonize`] runs the whole pipeline once.

use std::sync::Arc;

use crate::buffer::Plane;
use crate::color::Transfer;
use crate::decode::Limits;
use crate::depth::{DepthEstimator, NormalsIntegratedDepth};
use crate::error::Result;
use crate::harmonize::{AlbedoHarmonizer, StatisticsHarmonizer};
use crate::intrinsic::{IntrinsicEstimator, RetinexDecomposer};
use crate::light::{FittedLight, Light, LightEstimator, LightOrigin, LightOverride};
use crate::normals::{ClassicalNormals, NormalsEstimator};
use crate::raster::Raster;
use crate::reshade::{NoReshade, Reshader};
use crate::shadow::{NoShadow, ShadowLayer, ShadowSettings};

pub mod analysis;
pub mod layers;
pub mod relight;
pub mod timing;

pub use analysis::{
    analyse_object, analyse_scene, crop_margin, no_progress, object_crop, object_rect, scene_image,
    scene_light_colors, AnalysisStep, ObjectAnalysis, ObjectCrop, SceneAnalysis,
};
pub use layers::{layer_names, LayerFile, LAYERS};
pub use relight::{
    albedo_for, apply_albedo, auto_albedo_edit, cast_shadow, lambertian, light_from_shadow_tip,
    recombine_relit, relight, render_full, reshade, shadow_geometry, AlbedoMode, AlbedoResult,
    Relit, ShadowGeometry, SHADOW_GRID,
};

/// The estimators and the re-shader the pipeline runs; each can be replaced
/// ([`crate::infer::build_stages`] builds them from the model configuration).
#[derive(Clone)]
pub struct Stages {
    pub intrinsic: Arc<dyn IntrinsicEstimator>,
    pub normals: Arc<dyn NormalsEstimator>,
    pub depth: Arc<dyn DepthEstimator>,
    pub albedo: Arc<dyn AlbedoHarmonizer>,
    pub light: Arc<dyn LightEstimator>,
    pub reshader: Arc<dyn Reshader>,
}

impl Default for Stages {
    /// The built-in, offline stages.
    fn default() -> Self {
        Self {
            intrinsic: Arc::new(RetinexDecomposer::default()),
            normals: Arc::new(ClassicalNormals::default()),
            depth: Arc::new(NormalsIntegratedDepth),
            albedo: Arc::new(StatisticsHarmonizer),
            light: Arc::new(FittedLight),
            reshader: Arc::new(NoReshade),
        }
    }
}

impl std::fmt::Debug for Stages {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Stages")
            .field("intrinsic", &self.intrinsic.name())
            .field("normals", &self.normals.name())
            .field("depth", &self.depth.name())
            .field("albedo", &self.albedo.name())
            .field("light", &self.light.name())
            .field("reshader", &self.reshader.name())
            .finish()
    }
}

/// Resolution and colour settings.
#[derive(Clone, Copy, Debug)]
pub struct Options {
    /// Long side, in pixels, of the object's working crop (`--max-size`).
    pub max_size: usize,
    /// Long side, in pixels, at which the background is analysed for the light.
    pub light_size: usize,
    /// Transfer function of 8/16-bit inputs.
    pub transfer: Transfer,
    /// Context around the object's bounding box, as a fraction of its long side.
    pub margin: f32,
    /// Decoder limits.
    pub limits: Limits,
    /// The object's shadow (on by default where a ground is found).
    pub shadow: ShadowSettings,
    /// Cast the shadow on an assumed floor where the scene shows none under
    /// the object (`--shadow on`); otherwise such an object casts none.
    pub shadow_assume_ground: bool,
    /// Share of the object photo's fine shading kept on the object when it
    /// is relit (`--fine-shading`, [`crate::fine_shading`]; 0 relights it
    /// all); `None`: the decomposition's default
    /// ([`crate::fine_shading::default_share`]).
    pub fine_shading: Option<f32>,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            max_size: 1024,
            light_size: 512,
            transfer: Transfer::Srgb,
            margin: 0.5,
            limits: Limits::default(),
            shadow: ShadowSettings::default(),
            shadow_assume_ground: false,
            fine_shading: None,
        }
    }
}

/// Everything one harmonization produced.
#[derive(Clone, Debug)]
pub struct Harmonization {
    pub composite: Raster,
    pub scene: SceneAnalysis,
    pub object: ObjectAnalysis,
    pub relit: Relit,
    /// The light actually used: the estimate in the composite's shading units
    /// ([`ObjectAnalysis::matched_light`]) with the overrides applied.
    pub light: Light,
    /// Estimated, or set by the user (any override).
    pub light_origin: LightOrigin,
    /// The object's shadow on the background, when one was cast.
    pub shadow: Option<ShadowLayer>,
    /// Why the shadow was on but none was cast.
    pub shadow_skipped: Option<NoShadow>,
}

/// The whole pipeline: light from `background`, object from `composite` and
/// its full-size `mask` (already checked), output at full resolution.
pub fn harmonize(
    stages: &Stages,
    background: &Raster,
    composite: &Raster,
    mask: &Plane,
    light_override: LightOverride,
    albedo: AlbedoMode,
    opts: &Options,
) -> Result<Harmonization> {
    let scene = analyse_scene(stages, scene_image(background, opts), None, no_progress)?;
    let object = analyse_object(stages, object_crop(composite, mask, opts)?, no_progress)?;
    let size = (composite.width(), composite.height());
    let mut light = light_override.apply(object.matched_light(&scene.light));
    if let Some(tip) = light_override.shadow_tip {
        light = light_from_shadow_tip(&light, &scene, &object, size, tip)?;
    }
    let light_origin = light_override.origin();
    let relit = relight(stages, &object, &light, light_origin, albedo)?;
    let (shadow, shadow_skipped) = cast_shadow(&scene, &object, size, &light, light.colors(), opts);
    let composite = render_full(
        composite,
        mask,
        &object,
        &relit,
        shadow.as_ref(),
        opts.transfer,
    );
    Ok(Harmonization {
        composite,
        scene,
        object,
        relit,
        light,
        light_origin,
        shadow,
        shadow_skipped,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::buffer::{bounding_box, Rgb};
    use crate::synthetic::{scene, SceneKind};
    use glam::Vec3;

    #[test]
    fn harmonize_synthetic_scene_keeps_outside_and_follows_the_light() {
        let sc = scene(
            SceneKind::Sphere,
            160,
            120,
            Vec3::new(0.5, 0.5, 0.7),
            0.2,
            7,
        );
        let raster =
            Raster::from_linear_u8(&sc.image.map(|p| p.map(|v| v.min(1.0))), Transfer::Srgb);
        let stages = Stages::default();
        // Shadow off: the old invariant (outside the mask untouched) holds exactly.
        let opts = Options {
            max_size: 96,
            shadow: ShadowSettings {
                enabled: false,
                ..ShadowSettings::default()
            },
            ..Options::default()
        };
        let run = |dir: Vec3| {
            let o = LightOverride {
                direction: Some(dir),
                strength: None,
                ambient: Some(0.1),
                ..Default::default()
            };
            harmonize(
                &stages,
                &raster,
                &raster,
                &sc.mask,
                o,
                AlbedoMode::Off,
                &opts,
            )
            .unwrap()
        };
        let left = run(Vec3::new(-0.8, 0.0, 0.6));
        let right = run(Vec3::new(0.8, 0.0, 0.6));
        let (Raster::Rgb8(a), Raster::Rgb8(b), Raster::Rgb8(input)) =
            (&left.composite, &right.composite, &raster)
        else {
            panic!("8-bit in, 8-bit out");
        };
        let rect = bounding_box(&sc.mask, 0.5).unwrap();
        let (mut left_side, mut right_side) = (0.0f64, 0.0f64);
        for (x, y, p) in input.enumerate_pixels() {
            let i = y as usize * sc.mask.width + x as usize;
            if sc.mask.data[i] <= 0.0 {
                assert_eq!(p, a.get_pixel(x, y));
                assert_eq!(p, b.get_pixel(x, y));
            } else if sc.mask.data[i] > 0.99 {
                // Light from the left brightens the object's left half relative to light from the right.
                let d = f64::from(a.get_pixel(x, y).0[1]) - f64::from(b.get_pixel(x, y).0[1]);
                if (x as usize) < rect.x + rect.width / 2 {
                    left_side += d;
                } else {
                    right_side += d;
                }
            }
        }
        assert!(
            left_side > 0.0 && right_side < 0.0,
            "left {left_side} right {right_side}"
        );
    }

    #[test]
    fn shadow_darkens_only_where_its_matte_reaches() {
        // A box standing on a floor: the bottom 60 rows face up, a wall above.
        let (w, h) = (200, 150);
        let mut image = Rgb::filled(w, h, [0.5, 0.45, 0.4]);
        let mut mask = Plane::filled(w, h, 0.0);
        for y in 50..110 {
            for x in 80..120 {
                mask.set(x, y, 1.0);
                image.set(x, y, [0.3, 0.5, 0.7]);
            }
        }
        let raster = Raster::from_linear_u8(&image, Transfer::Srgb);
        let opts = Options {
            max_size: 128,
            shadow_assume_ground: true,
            ..Options::default()
        };
        let o = LightOverride {
            direction: Some(Vec3::new(-0.8, 0.6, 0.2)),
            strength: Some(1.0),
            ambient: Some(0.2),
            ..Default::default()
        };
        let run = |opts: &Options| {
            harmonize(
                &Stages::default(),
                &raster,
                &raster,
                &mask,
                o,
                AlbedoMode::Off,
                opts,
            )
            .unwrap()
        };
        let h = run(&opts);
        let shadow = h.shadow.as_ref().expect("a shadow on the assumed floor");
        let (Raster::Rgb8(out), Raster::Rgb8(input)) = (&h.composite, &raster) else {
            panic!("8-bit in, 8-bit out");
        };
        let matte = shadow.full_matte(w, raster.height());
        let mut darker = 0usize;
        for (x, y, p) in input.enumerate_pixels() {
            let (xu, yu) = (x as usize, y as usize);
            if mask.get(xu, yu) > 0.0 {
                continue;
            }
            if matte.get(xu, yu) <= 0.0 && shadow.darkening_at(xu, yu).is_none() {
                assert_eq!(
                    p,
                    out.get_pixel(x, y),
                    "untouched outside mask and matte at {x},{y}"
                );
            } else if out.get_pixel(x, y).0[1] < p.0[1] {
                darker += 1;
            }
        }
        assert!(darker > 100, "the shadow darkened {darker} pixels");
        // Light from the left: the shadow lies right of the box.
        assert!(shadow.extent.x + shadow.extent.width > 125);
        assert!(matte.get(140, 106) > matte.get(60, 106));
        // Off: nothing outside the mask changes.
        let off = run(&Options {
            shadow: ShadowSettings {
                enabled: false,
                ..ShadowSettings::default()
            },
            ..opts
        });
        assert!(off.shadow.is_none());
        let Raster::Rgb8(out_off) = &off.composite else {
            panic!()
        };
        for (x, y, p) in input.enumerate_pixels() {
            if mask.get(x as usize, y as usize) <= 0.0 {
                assert_eq!(p, out_off.get_pixel(x, y));
            }
        }
    }
}
