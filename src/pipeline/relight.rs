//! Relighting an analysed object: the albedo edit (through the stages'
//! harmonizer, so the `albedo` slot works everywhere), the Lambertian
//! shading under a light, one validated re-shade, and the recombination with
//! the light's colour; then the object's shadow and the full-resolution
//! output. [`relight`] runs them in order; the editor calls the parts
//! separately to cache the slow ones (the albedo edit) between drag frames.

use crate::buffer::{Normals, Plane, Rgb};
use crate::color::Transfer;
use crate::compose::{blend_rgb, recombine};
use crate::error::{Error, Result};
use crate::harmonize::{apply_edit_image, AlbedoEdit, AlbedoHarmonizer, AlbedoParts};
use crate::light::{Light, LightColors, LightOrigin};
use crate::output::{apply_change, change_ratio, ObjectChange};
use crate::raster::Raster;
use crate::reshade::{ReshadeInput, Reshader};
use crate::shading::{composite_tint, lambertian_composite};
use crate::shadow::{Caster, Ground, NoShadow, ShadowLayer};

use super::{ObjectAnalysis, Options, SceneAnalysis, Stages};

/// How the object's albedo is edited.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum AlbedoMode {
    /// Estimated from statistics, moved `strength` in \[0,1\] of the way,
    /// setting only `parts` of the edit (`None`: the harmonizer's default for
    /// the decomposition, [`AlbedoHarmonizer::default_parts`]).
    Auto {
        strength: f32,
        #[serde(default)]
        parts: Option<AlbedoParts>,
    },
    /// Set by hand.
    Manual(AlbedoEdit),
    /// Unchanged.
    Off,
}

impl Default for AlbedoMode {
    fn default() -> Self {
        AlbedoMode::Auto {
            strength: 0.5,
            parts: None,
        }
    }
}

/// The relit object at working resolution.
#[derive(Clone, Debug)]
pub struct Relit {
    /// Composite Lambertian shading `S~c`.
    pub lambertian: Plane,
    /// Re-shaded composite shading.
    pub refined: Plane,
    /// The albedo edit that was applied.
    pub edit: AlbedoEdit,
    /// Harmonized composite albedo `A^h = a edit(A) + (1 - a) A`.
    pub albedo: Rgb,
    /// `A^h * refined`, linear RGB.
    pub result: Rgb,
    /// The object's change `edit(A) * refined / (A * S)` per channel.
    pub ratio: Rgb,
}

/// The albedo side of a relight: the automatic estimate, the edit applied,
/// the edited object albedo and the harmonized composite albedo.
#[derive(Clone, Debug)]
pub struct AlbedoResult {
    /// The automatic estimate (before any hand adjustments; the edit itself
    /// when it was set by hand).
    pub estimate: AlbedoEdit,
    /// The edit applied.
    pub edit: AlbedoEdit,
    /// `edit(A)` over the whole crop.
    pub edited: Rgb,
    /// `A^h = a edit(A) + (1 - a) A`.
    pub harmonized: Rgb,
}

/// Applies `edit` to the object's albedo (`estimate` is carried along for
/// display): the slow part of a relight (~60 ms/MP), cached by the editor.
#[must_use]
pub fn apply_albedo(
    object: &ObjectAnalysis,
    estimate: AlbedoEdit,
    edit: AlbedoEdit,
) -> AlbedoResult {
    let a = &object.intrinsic.albedo;
    let edited = apply_edit_image(a, &edit);
    let harmonized = blend_rgb(&edited, a, &object.mask);
    AlbedoResult {
        estimate,
        edit,
        edited,
        harmonized,
    }
}

/// The albedo side for `mode`: the stages' harmonizer for
/// [`AlbedoMode::Auto`] ([`auto_albedo_edit`]), the given edit, or none.
pub fn albedo_for(
    stages: &Stages,
    object: &ObjectAnalysis,
    mode: AlbedoMode,
) -> Result<AlbedoResult> {
    let (estimate, edit) = match mode {
        AlbedoMode::Auto { strength, parts } => {
            let e = auto_albedo_edit(stages.albedo.as_ref(), object, strength, parts)?;
            (e, e)
        }
        AlbedoMode::Manual(e) => (e, e),
        AlbedoMode::Off => (AlbedoEdit::default(), AlbedoEdit::default()),
    };
    Ok(apply_albedo(object, estimate, edit))
}

/// The composite's Lambertian shading `S~c` for `light` (the object's
/// shading under the mask, the crop's own around it).
#[must_use]
pub fn lambertian(object: &ObjectAnalysis, light: &Light) -> Plane {
    lambertian_composite(
        &object.normals,
        light,
        &object.mask,
        &object.intrinsic.shading,
    )
}

/// Runs `reshader` on the Lambertian composite (the paper's channels) for a
/// light that is estimated or the user's (`origin`), checks its output (same
/// size, finite) and keeps its mean level inside the object within
/// [`crate::reshade::LEVEL_BAND`] of the Lambertian's.
pub fn reshade(
    reshader: &dyn Reshader,
    object: &ObjectAnalysis,
    lambertian: &Plane,
    origin: LightOrigin,
) -> Result<Plane> {
    let rgb = recombine(&object.intrinsic.albedo, lambertian);
    let mut refined = reshader.reshade(&ReshadeInput {
        mask: &object.mask,
        rgb: &rgb,
        lambertian,
        normals: &object.normals,
        depth: &object.depth,
        origin,
    })?;
    check_refined(reshader.name(), &refined, lambertian)?;
    crate::reshade::guard_level(
        &mut refined,
        lambertian,
        &object.mask,
        crate::reshade::LEVEL_BAND,
    );
    Ok(refined)
}

/// Relights an analysed object under `light` (estimated or set by the user,
/// `origin`, which the re-shading network is told) with the albedo edit
/// `albedo`: [`albedo_for`], [`lambertian`], [`reshade`], [`recombine_relit`].
pub fn relight(
    stages: &Stages,
    object: &ObjectAnalysis,
    light: &Light,
    origin: LightOrigin,
    albedo: AlbedoMode,
) -> Result<Relit> {
    let lam = lambertian(object, light);
    let refined = reshade(stages.reshader.as_ref(), object, &lam, origin)?;
    let albedo = albedo_for(stages, object, albedo)?;
    Ok(recombine_relit(object, light, lam, refined, &albedo))
}

/// Checks a re-shader's output against its Lambertian input: same size, finite.
fn check_refined(name: &str, refined: &Plane, lambertian: &Plane) -> Result<()> {
    if (refined.width, refined.height) != (lambertian.width, lambertian.height) {
        return Err(Error::Reshade(format!(
            "{name} returned {}x{} for a {}x{} input",
            refined.width, refined.height, lambertian.width, lambertian.height
        )));
    }
    if refined.data.iter().any(|v| !v.is_finite()) {
        return Err(Error::Reshade(format!(
            "{name} produced NaN or infinite shading"
        )));
    }
    Ok(())
}

/// The harmonizer's automatic edit for the object, `strength` of the way,
/// keeping only `parts` of it (`None`: the harmonizer's default for this
/// decomposition, [`AlbedoHarmonizer::default_parts`]; for the built-in
/// statistics match that is nothing when the shading is RGB, since the
/// light's colour is already out of the albedo, and everything when it is
/// grey).
pub fn auto_albedo_edit(
    harmonizer: &dyn AlbedoHarmonizer,
    object: &ObjectAnalysis,
    strength: f32,
    parts: Option<AlbedoParts>,
) -> Result<AlbedoEdit> {
    let e = harmonizer.estimate(&object.intrinsic.albedo, &object.mask, strength)?;
    let parts = parts.unwrap_or_else(|| harmonizer.default_parts(object.intrinsic.tint.is_some()));
    Ok(parts.restrict(e))
}

/// Recombines a relit object (the last step of [`relight`], shared with the
/// editor's export): the result is `A^h * refined * colour`, the colour
/// being the light's under the object ([`Light::tint_at`]) and the crop's
/// own shading colour around it ([`composite_tint`]); the change the
/// full-resolution output applies is `edit(A) * refined * light colour / I`
/// (the decomposition satisfies `A * S == I`, so the old value is the crop).
#[must_use]
pub fn recombine_relit(
    object: &ObjectAnalysis,
    light: &Light,
    lambertian: Plane,
    refined: Plane,
    albedo: &AlbedoResult,
) -> Relit {
    use rayon::prelude::*;
    let (w, h) = (object.mask.width, object.mask.height);
    let mut result = Rgb::filled(w, h, [0.0; 3]);
    let mut new_object = result.clone();
    result
        .data
        .par_iter_mut()
        .zip(new_object.data.par_iter_mut())
        .enumerate()
        .for_each(|(i, (r, o))| {
            let t = light.tint_at(object.normals.data[i]);
            let c = composite_tint(object.mask.data[i], t, object.intrinsic.tint_at(i));
            let s = refined.data[i];
            let (hc, e) = (albedo.harmonized.data[i], albedo.edited.data[i]);
            for k in 0..3 {
                r[k] = hc[k] * s * c[k];
                o[k] = e[k] * s * t[k];
            }
        });
    let ratio = change_ratio(&new_object, &object.image);
    Relit {
        lambertian,
        refined,
        edit: albedo.edit,
        albedo: albedo.harmonized.clone(),
        result,
        ratio,
    }
}

/// Writes the relit object, and its shadow if any, into a copy of the
/// full-resolution composite.
#[must_use]
pub fn render_full(
    composite: &Raster,
    mask: &Plane,
    object: &ObjectAnalysis,
    relit: &Relit,
    shadow: Option<&ShadowLayer>,
    transfer: Transfer,
) -> Raster {
    let mut out = composite.clone();
    let change = ObjectChange {
        rect: object.rect,
        ratio: relit.ratio.clone(),
        original: object.image.clone(),
    };
    apply_change(&mut out, mask, &change, shadow, transfer);
    out
}

/// Long side of the grid the CLI and the export compute a shadow on (it is
/// soft, so it is upsampled bilinearly to the full resolution).
pub const SHADOW_GRID: usize = 1024;

/// The object as a shadow caster and the ground it stands on, in the composite's pixels.
#[derive(Clone, Debug)]
pub struct ShadowGeometry {
    pub caster: Caster,
    pub ground: Ground,
}

/// The [`ShadowGeometry`] of an analysed object in a composite of `size`
/// pixels, from the scene's normals. `Err` says why no shadow is cast: an
/// empty mask, or no floor under the object unless `assume_ground`.
pub fn shadow_geometry(
    scene_normals: &Normals,
    size: (usize, usize),
    object: &ObjectAnalysis,
    assume_ground: bool,
) -> std::result::Result<ShadowGeometry, NoShadow> {
    let caster = Caster::new(&object.mask, object.rect).ok_or(NoShadow::EmptyMask)?;
    let ground = match Ground::find(scene_normals, size, &caster) {
        Ok(g) => g,
        Err(_) if assume_ground => Ground::assumed(),
        Err(e) => return Err(e.into()),
    };
    Ok(ShadowGeometry { caster, ground })
}

/// The object's shadow in a composite of `size` pixels under `light` (the
/// composite's shading units) with `colors`, as `opts.shadow` sets it. The
/// second value says why none was cast although the shadow is on.
#[must_use]
pub fn cast_shadow(
    scene: &SceneAnalysis,
    object: &ObjectAnalysis,
    size: (usize, usize),
    light: &Light,
    colors: LightColors,
    opts: &Options,
) -> (Option<ShadowLayer>, Option<NoShadow>) {
    if !opts.shadow.enabled {
        return (None, None);
    }
    match shadow_geometry(&scene.normals, size, object, opts.shadow_assume_ground) {
        Ok(g) => (
            crate::shadow::cast(
                &g.caster,
                &g.ground,
                light,
                colors,
                opts.shadow,
                size,
                SHADOW_GRID,
            ),
            None,
        ),
        Err(note) => (None, Some(note)),
    }
}

/// `light` turned so the shadow of the object's top falls `tip` object
/// heights from its foot (on the scene's floor, or an assumed one), strength
/// and ambient kept. A tip below the foot (toward the camera) puts the light
/// behind the object (`z < 0`), as the editor's shadow tool does.
pub fn light_from_shadow_tip(
    light: &Light,
    scene: &SceneAnalysis,
    object: &ObjectAnalysis,
    size: (usize, usize),
    tip: glam::Vec2,
) -> Result<Light> {
    let g = shadow_geometry(&scene.normals, size, object, true)
        .map_err(|e| Error::Invalid(e.to_string()))?;
    let h = g.caster.height();
    let d = crate::shadow::light_from_shadow(g.ground.normal, tip * h, h).ok_or_else(|| {
        Error::Invalid(format!(
            "no light casts a shadow {tip} object heights from the foot"
        ))
    })?;
    // A unit vector already (`light_from_shadow`).
    Ok(Light {
        direction: d * light.strength(),
        ..*light
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::harmonize::StatisticsHarmonizer;
    use crate::intrinsic::Intrinsic;
    use glam::Vec3;

    #[test]
    fn a_coloured_light_tints_the_object_and_leaves_its_surroundings() {
        let (w, h) = (24, 16);
        let mut mask = Plane::filled(w, h, 0.0);
        for y in 4..12 {
            for x in 6..18 {
                mask.set(x, y, 1.0);
            }
        }
        let image = Rgb::filled(w, h, [0.3, 0.3, 0.3]);
        let object = ObjectAnalysis::facing(
            image.clone(),
            mask.clone(),
            Intrinsic::grey(Rgb::filled(w, h, [0.5; 3]), Plane::filled(w, h, 0.6)),
        );
        let c = [1.4, 0.9, 0.6];
        let c = c.map(|v| v / crate::color::luminance(c));
        let warm = Light::new(Vec3::Z, 0.5, 0.1).with_colors(LightColors {
            direct: c,
            ambient: c,
        });
        let r = relight(
            &Stages::default(),
            &object,
            &warm,
            LightOrigin::Set,
            AlbedoMode::Off,
        )
        .unwrap();
        let inside = r.result.get(10, 8);
        let outside = r.result.get(1, 1);
        assert!(inside[0] > inside[1] && inside[1] > inside[2], "{inside:?}");
        assert!(
            outside.iter().all(|&v| (v - 0.3).abs() < 1e-5),
            "{outside:?}"
        );
        let white = relight(
            &Stages::default(),
            &object,
            &Light::new(Vec3::Z, 0.5, 0.1),
            LightOrigin::Set,
            AlbedoMode::Off,
        )
        .unwrap();
        let g = white.result.get(10, 8);
        assert!((g[0] - g[2]).abs() < 1e-6);
        // Same luminance either way (the colours have unit luminance).
        let lum = crate::color::luminance;
        assert!((lum(inside) - lum(g)).abs() < 1e-4);
    }

    /// A re-shader that darkens the object five-fold comes back at 0.85x the
    /// Lambertian's level (the level guard), its pattern kept.
    #[test]
    fn reshading_moves_the_level_at_most_by_the_band() {
        struct Darken;
        impl Reshader for Darken {
            fn name(&self) -> &str {
                "darken"
            }
            fn reshade(&self, input: &ReshadeInput<'_>) -> Result<Plane> {
                let mut s = input.lambertian.map(|v| 0.2 * v);
                s.set(0, 0, 0.0);
                Ok(s)
            }
        }
        let (w, h) = (24, 16);
        let mask = Plane::filled(w, h, 1.0);
        let object = ObjectAnalysis::facing(
            Rgb::filled(w, h, [0.3; 3]),
            mask,
            Intrinsic::grey(Rgb::filled(w, h, [0.5; 3]), Plane::filled(w, h, 0.6)),
        );
        let lam = lambertian(&object, &Light::new(Vec3::Z, 0.5, 0.1));
        let out = reshade(&Darken, &object, &lam, LightOrigin::Estimated).unwrap();
        let mean = |p: &Plane| p.data.iter().sum::<f32>() / p.data.len() as f32;
        let ratio = mean(&out) / mean(&lam);
        assert!(
            (ratio - (1.0 - crate::reshade::LEVEL_BAND)).abs() < 1e-4,
            "{ratio}"
        );
        assert_eq!(out.get(0, 0), 0.0);
        assert!((out.get(5, 5) / lam.get(5, 5) - out.get(9, 9) / lam.get(9, 9)).abs() < 1e-5);
    }

    #[test]
    fn with_rgb_shading_the_auto_albedo_edit_keeps_the_colour() {
        // A red object in a blue room: the classical case moves its colour.
        let mut object = ObjectAnalysis::red_in_blue_room();
        let grey = auto_albedo_edit(&StatisticsHarmonizer, &object, 1.0, None).unwrap();
        assert!(grey.white_balance != [1.0; 3], "{grey:?}");
        let (w, h) = (object.mask.width, object.mask.height);
        object.intrinsic.tint = Some(Rgb::filled(w, h, [1.0; 3]));
        let rgb = auto_albedo_edit(&StatisticsHarmonizer, &object, 1.0, None).unwrap();
        // With RGB shading nothing follows the surroundings (the curve is per
        // channel around one pivot, so it too would grey the colour).
        assert_eq!(rgb, AlbedoParts::NONE.restrict(grey));
        let kept = crate::harmonize::apply_edit([0.7, 0.2, 0.2], &rgb);
        assert!(
            kept.iter()
                .zip([0.7, 0.2, 0.2])
                .all(|(a, b)| (a - b).abs() < 1e-6),
            "{kept:?}"
        );
        // Asked for by name, the parts apply whatever the decomposition.
        let all = auto_albedo_edit(&StatisticsHarmonizer, &object, 1.0, Some(AlbedoParts::ALL));
        assert_eq!(all.unwrap(), grey);
    }
}
