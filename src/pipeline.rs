//! The stages in order (DESIGN §2). Analysis (decomposition, normals, depth,
//! light fit) is separate from relighting (Lambertian shading, re-shading,
//! albedo edit, recombination) so an interactive front end analyses once and
//! relights on every edit.

use std::path::Path;
use std::sync::Arc;

use glam::Vec3;

use crate::buffer::{bounding_box, Normals, Plane, Rect, Rgb};
use crate::color::Transfer;
use crate::compose::{blend_rgb, recombine};
use crate::decode::Limits;
use crate::depth::{DepthEstimator, NormalsIntegratedDepth};
use crate::error::{Error, Result};
use crate::export;
use crate::harmonize::{apply_edit_image, estimate_edit, AlbedoEdit};
use crate::intrinsic::{Intrinsic, IntrinsicEstimator, RetinexDecomposer};
use crate::light::{
    fit_light, fit_light_colors, valid_pixels, Light, LightColors, LightFit, LightOrigin,
};
use crate::normals::{ClassicalNormals, NormalsEstimator};
use crate::output::{apply_change, change_ratio, ObjectChange};
use crate::raster::Raster;
use crate::resample::{fit_within, resize_plane, resize_rgb};
use crate::reshade::{NoReshade, ReshadeInput, Reshader};
use crate::shading::{composite_tint, lambertian_composite};
use crate::shadow::{Caster, Ground, NoShadow, ShadowLayer, ShadowSettings};

/// A method that estimates the object's albedo edit (paper section 3.1)
/// for [`AlbedoMode::Auto`]. The built-in is [`StatisticsHarmonizer`]; the
/// `albedo` model slot ([`crate::infer`]) plugs in a network.
pub trait AlbedoHarmonizer: Send + Sync {
    /// A short name for logs and the status bar.
    fn name(&self) -> &str;
    /// The edit for the object selected by the soft `mask` in the working
    /// crop's albedo `albedo` (linear RGB), moved `strength` in \[0,1\] of the
    /// way from the identity.
    fn estimate(&self, albedo: &Rgb, mask: &Plane, strength: f32) -> Result<AlbedoEdit>;
}

/// Closed-form statistics matching of the object's albedo against its
/// surroundings in the crop (mask 0) ([`estimate_edit`]).
#[derive(Clone, Copy, Debug, Default)]
pub struct StatisticsHarmonizer;

impl AlbedoHarmonizer for StatisticsHarmonizer {
    fn name(&self) -> &str {
        "statistics matching"
    }

    fn estimate(&self, albedo: &Rgb, mask: &Plane, strength: f32) -> Result<AlbedoEdit> {
        let surround = mask.map(|m| if m <= 0.0 { 1.0 } else { 0.0 });
        Ok(estimate_edit(albedo, mask, albedo, &surround, strength))
    }
}

/// The estimators and the re-shader the pipeline runs; each can be replaced
/// ([`crate::infer::build_stages`] builds them from the model configuration).
#[derive(Clone)]
pub struct Stages {
    pub intrinsic: Arc<dyn IntrinsicEstimator>,
    pub normals: Arc<dyn NormalsEstimator>,
    pub depth: Arc<dyn DepthEstimator>,
    pub albedo: Arc<dyn AlbedoHarmonizer>,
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
        }
    }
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

/// Analyses a background for its light.
pub fn analyse_scene(
    stages: &Stages,
    background: &Raster,
    opts: &Options,
) -> Result<SceneAnalysis> {
    let full = background.to_linear(opts.transfer);
    let (w, h) = fit_within(full.width, full.height, opts.light_size);
    let image = resize_rgb(&full, w, h);
    drop(full);
    analyse_scene_linear(stages, image, None)
}

/// Analyses a working-size linear background; `exclude` masks pixels out of the light fit.
pub fn analyse_scene_linear(
    stages: &Stages,
    image: Rgb,
    exclude: Option<&Plane>,
) -> Result<SceneAnalysis> {
    analyse_scene_steps(stages, image, exclude, |_| Ok::<(), Error>(()))
}

/// The steps of a scene or object analysis, in order, as reported to a
/// progress callback (a scene has no depth step, an object no light fit).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AnalysisStep {
    Decomposition,
    Normals,
    Depth,
    Light,
}

/// [`analyse_scene_linear`] calling `before(step)` ahead of each step, so a
/// front end can show progress and stop early: an `Err` from `before` is
/// returned as is.
pub fn analyse_scene_steps<E: From<Error>>(
    stages: &Stages,
    image: Rgb,
    exclude: Option<&Plane>,
    mut before: impl FnMut(AnalysisStep) -> std::result::Result<(), E>,
) -> std::result::Result<SceneAnalysis, E> {
    before(AnalysisStep::Decomposition)?;
    let intrinsic = stages.intrinsic.decompose(&image)?;
    before(AnalysisStep::Normals)?;
    let normals = stages.normals.scene_normals(&image, &intrinsic.shading)?;
    before(AnalysisStep::Light)?;
    let valid = valid_pixels(&image, exclude);
    let mut warnings = Vec::new();
    let (fit, light) = match fit_light(&intrinsic.shading, &normals, &valid) {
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

/// The crop rectangle: the mask's bounding box plus `margin` of its long side (at least 16 px).
#[must_use]
pub fn object_rect(mask: &Plane, margin: f32) -> Option<Rect> {
    let bbox = bounding_box(mask, 0.0)?;
    let m = ((bbox.width.max(bbox.height) as f32 * margin) as usize).max(16);
    Some(bbox.expanded(m, mask.width, mask.height))
}

/// Analyses the object region of a composite. `mask` is full-size, soft, and
/// must already have passed [`crate::decode::check_mask`].
pub fn analyse_object(
    stages: &Stages,
    composite: &Raster,
    mask: &Plane,
    opts: &Options,
) -> Result<ObjectAnalysis> {
    let (rect, image, mask) = object_crop(composite, mask, opts)?;
    analyse_object_linear(stages, rect, image, mask)
}

/// The object's crop of a composite at working resolution: its rectangle
/// ([`object_rect`]), the linear RGB crop and the soft mask, both fitted
/// within `opts.max_size`.
pub fn object_crop(composite: &Raster, mask: &Plane, opts: &Options) -> Result<(Rect, Rgb, Plane)> {
    let rect = object_rect(mask, opts.margin)
        .ok_or_else(|| Error::Invalid("mask selects no pixel".into()))?;
    let (w, h) = fit_within(rect.width, rect.height, opts.max_size);
    let image = resize_rgb(&composite.linear_region(rect, opts.transfer), w, h);
    let mask = resize_plane(&mask.crop(rect), w, h).map(|a| a.clamp(0.0, 1.0));
    Ok((rect, image, mask))
}

/// Analyses a working-size crop.
pub fn analyse_object_linear(
    stages: &Stages,
    rect: Rect,
    image: Rgb,
    mask: Plane,
) -> Result<ObjectAnalysis> {
    analyse_object_steps(stages, rect, image, mask, |_| Ok::<(), Error>(()))
}

/// [`analyse_object_linear`] calling `before(step)` ahead of each step
/// (decomposition, normals, depth), like [`analyse_scene_steps`].
pub fn analyse_object_steps<E: From<Error>>(
    stages: &Stages,
    rect: Rect,
    image: Rgb,
    mask: Plane,
    mut before: impl FnMut(AnalysisStep) -> std::result::Result<(), E>,
) -> std::result::Result<ObjectAnalysis, E> {
    before(AnalysisStep::Decomposition)?;
    let intrinsic = stages.intrinsic.decompose(&image)?;
    before(AnalysisStep::Normals)?;
    let normals = stages
        .normals
        .object_normals(&image, &intrinsic.shading, &mask)?;
    before(AnalysisStep::Depth)?;
    let depth = stages.depth.depth(&image, &normals, &mask)?;
    Ok(ObjectAnalysis {
        rect,
        image,
        mask,
        intrinsic,
        normals,
        depth,
    })
}

/// How the object's albedo is edited.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum AlbedoMode {
    /// Estimated from statistics, moved `strength` in \[0,1\] of the way.
    Auto { strength: f32 },
    /// Set by hand.
    Manual(AlbedoEdit),
    /// Unchanged.
    Off,
}

impl Default for AlbedoMode {
    fn default() -> Self {
        AlbedoMode::Auto { strength: 0.5 }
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

/// Relights an analysed object under `light` (estimated or set by the user,
/// `origin`, which the re-shading network is told) with the albedo edit `albedo`.
pub fn relight(
    stages: &Stages,
    object: &ObjectAnalysis,
    light: &Light,
    origin: LightOrigin,
    albedo: AlbedoMode,
) -> Result<Relit> {
    let a = &object.intrinsic.albedo;
    let s = &object.intrinsic.shading;
    let lambertian = lambertian_composite(&object.normals, light, &object.mask, s);
    let rgb = recombine(a, &lambertian);
    let input = ReshadeInput {
        mask: &object.mask,
        rgb: &rgb,
        lambertian: &lambertian,
        normals: &object.normals,
        depth: &object.depth,
        origin,
    };
    let refined = stages.reshader.reshade(&input)?;
    check_refined(stages.reshader.name(), &refined, &lambertian)?;
    let edit = match albedo {
        AlbedoMode::Auto { strength } => {
            auto_albedo_edit(stages.albedo.as_ref(), object, strength)?
        }
        AlbedoMode::Manual(e) => e,
        AlbedoMode::Off => AlbedoEdit::default(),
    };
    let edited = apply_edit_image(a, &edit);
    let harmonized = blend_rgb(&edited, a, &object.mask);
    Ok(recombine_relit(
        object, light, lambertian, refined, edit, &edited, harmonized,
    ))
}

/// Checks a re-shader's output against its Lambertian input: same size, finite.
pub fn check_refined(name: &str, refined: &Plane, lambertian: &Plane) -> Result<()> {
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

/// The automatic albedo edit of an analysed object: `harmonizer`'s estimate,
/// moved `strength` of the way. When the decomposition put the light's
/// colour in the shading (it has a tint: the learned intrinsic network), the
/// albedo's colour is the object's own, so the edit keeps it: white balance
/// and saturation stay neutral and only the exposure and the tone curve
/// follow the surroundings (what differs between two cameras' albedos).
/// With grey shading (the classical Retinex) the source light's colour is
/// still in the albedo, and the whole estimate applies.
pub fn auto_albedo_edit(
    harmonizer: &dyn AlbedoHarmonizer,
    object: &ObjectAnalysis,
    strength: f32,
) -> Result<AlbedoEdit> {
    let e = harmonizer.estimate(&object.intrinsic.albedo, &object.mask, strength)?;
    Ok(if object.intrinsic.tint.is_some() {
        AlbedoEdit {
            white_balance: [1.0; 3],
            saturation: 1.0,
            ..e
        }
    } else {
        e
    })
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
    edit: AlbedoEdit,
    edited: &Rgb,
    harmonized: Rgb,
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
            let (hc, e) = (harmonized.data[i], edited.data[i]);
            for k in 0..3 {
                r[k] = hc[k] * s * c[k];
                o[k] = e[k] * s * t[k];
            }
        });
    let ratio = change_ratio(&new_object, &object.image);
    Relit {
        lambertian,
        refined,
        edit,
        albedo: harmonized,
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

/// Expresses a light fitted on the separately decomposed background in the
/// composite's shading units. Each decomposition fixes its own scale (albedo
/// and shading are only defined up to a factor), so the light is scaled by
/// `k = mean(S) / mean(max(n . l, 0) + c)` over the object's surroundings in
/// the crop (mask 0, valid pixels), clamped to [1/4, 4]: the light then
/// reproduces, on average, the composite's own shading around the object.
/// Unchanged when fewer than [`crate::light::MIN_FIT_PIXELS`] pixels qualify.
#[must_use]
pub fn match_light_scale(light: &Light, object: &ObjectAnalysis) -> Light {
    let valid = valid_pixels(&object.image, Some(&object.mask));
    let (mut predicted, mut observed, mut n) = (0.0f64, 0.0f64, 0usize);
    for i in 0..valid.data.len() {
        if valid.data[i] > 0.0 {
            let nrm = object.normals.data[i];
            predicted += f64::from(nrm.dot(light.direction).max(0.0) + light.ambient);
            observed += f64::from(object.intrinsic.shading.data[i]);
            n += 1;
        }
    }
    if n < crate::light::MIN_FIT_PIXELS || predicted <= 1e-9 {
        return *light;
    }
    let k = ((observed / predicted) as f32).clamp(0.25, 4.0);
    Light {
        direction: light.direction * k,
        ambient: light.ambient * k,
        ..*light
    }
}

/// Replaces parts of the estimated light.
#[derive(Clone, Copy, Debug, Default)]
pub struct LightOverride {
    /// The light vector `l` (direction scaled by strength).
    pub direction: Option<Vec3>,
    /// The directional strength `|l|`, applied after `direction`.
    pub strength: Option<f32>,
    /// The ambient term.
    pub ambient: Option<f32>,
    /// The directional term's colour (linear RGB, scaled to unit luminance).
    pub color: Option<[f32; 3]>,
    /// The ambient term's colour (linear RGB, scaled to unit luminance).
    pub ambient_color: Option<[f32; 3]>,
    /// Where the shadow of the object's top should fall, from its foot, in
    /// units of the object's height (image x right, y down): sets the
    /// light's direction as the editor's shadow tool does (`--shadow-tip`).
    pub shadow_tip: Option<glam::Vec2>,
}

impl LightOverride {
    /// Where a light with these overrides comes from: any override of the
    /// direction, strength or ambient makes it the user's
    /// ([`LightOrigin::Set`]; the network then keeps its level). A colour
    /// alone does not: the network sees the shading's luminance only.
    #[must_use]
    pub fn origin(&self) -> LightOrigin {
        if self.direction.is_none()
            && self.strength.is_none()
            && self.ambient.is_none()
            && self.shadow_tip.is_none()
        {
            LightOrigin::Estimated
        } else {
            LightOrigin::Set
        }
    }

    /// `light` with the overridden parts replaced.
    #[must_use]
    pub fn apply(&self, mut light: Light) -> Light {
        if let Some(d) = self.direction {
            light.direction = d;
        }
        if let Some(s) = self.strength {
            light.direction = light.unit_direction() * s.max(0.0);
        }
        if let Some(c) = self.ambient {
            light.ambient = c.max(0.0);
        }
        let unit = |c: [f32; 3]| {
            let c = c.map(|v| if v.is_finite() { v.max(0.0) } else { 0.0 });
            let l = crate::color::luminance(c);
            if l > 1e-6 {
                c.map(|v| v / l)
            } else {
                crate::light::WHITE
            }
        };
        if let Some(c) = self.color {
            light.color = unit(c);
        }
        if let Some(c) = self.ambient_color {
            light.ambient_color = unit(c);
        }
        light
    }
}

/// `light` turned so the shadow of the object's top falls `tip` object
/// heights from its foot (on the scene's floor, or an assumed one), strength
/// and ambient kept, `z >= 0` as in the editor.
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
    let d = Vec3::new(d.x, d.y, d.z.max(0.0)).normalize_or(Vec3::Y);
    Ok(Light {
        direction: d * light.strength(),
        ..*light
    })
}

/// Everything one harmonization produced.
#[derive(Clone, Debug)]
pub struct Harmonization {
    pub composite: Raster,
    pub scene: SceneAnalysis,
    pub object: ObjectAnalysis,
    pub relit: Relit,
    /// The light actually used: the estimate in the composite's shading units
    /// ([`match_light_scale`]) with the overrides applied.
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
    let scene = analyse_scene(stages, background, opts)?;
    let object = analyse_object(stages, composite, mask, opts)?;
    let size = (composite.width(), composite.height());
    let mut light = light_override.apply(match_light_scale(&scene.light, &object));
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

/// The files [`Harmonization::write_layers`] writes, so front ends can check
/// them against inputs and outputs before any work.
pub const LAYER_FILES: [&str; 27] = [
    "albedo.png",
    "albedo.exr",
    "shading.png",
    "shading.exr",
    "shading_rgb.exr",
    "normals.png",
    "depth.png",
    "mask.png",
    "lambertian.png",
    "lambertian.exr",
    "refined_shading.png",
    "refined_shading.exr",
    "harmonized_albedo.png",
    "harmonized_albedo.exr",
    "composite.png",
    "bg_albedo.png",
    "bg_albedo.exr",
    "bg_shading.png",
    "bg_shading.exr",
    "bg_shading_rgb.exr",
    "bg_normals.png",
    "bg_valid.png",
    "shadow.png",
    "shadow.exr",
    "reshade_input.npy",
    "light.json",
    "layers.json",
];

/// Where the object layers sit in the composite, written next to them.
#[derive(Debug, serde::Serialize)]
struct LayersInfo<'a> {
    /// The composite region the object layers cover, in composite pixels.
    crop: Rect,
    /// Size of the object layers (working resolution).
    working_size: [usize; 2],
    /// Size of the background layers.
    background_size: [usize; 2],
    light: crate::light::LightJson,
    /// `estimated` or `set` (the re-shading network's `light_set` channel).
    light_origin: LightOrigin,
    /// The composite region the shadow darkens (`null`: no shadow).
    shadow_rect: Option<Rect>,
    fit_rms: Option<f32>,
    fit_valid_pixels: Option<usize>,
    albedo_edit: AlbedoEdit,
    stages: [&'a str; 4],
}

impl Harmonization {
    /// Writes every layer into `dir` (created if missing): object layers at
    /// working resolution (`albedo`, `shading`, `normals`, `depth`, `mask`,
    /// `lambertian`, `refined_shading`, `harmonized_albedo`, `composite`), the
    /// background's `bg_albedo`, `bg_shading`, `bg_normals`, `bg_valid`, as
    /// 16-bit PNG (colour and shading sRGB-encoded, normals `(n+1)/2`, depth and
    /// mask linear), albedo and shading also as linear EXR, the shadow's
    /// occlusion matte `shadow.png` at the composite's full resolution (16-bit,
    /// 0 = untouched) and `shadow.exr` (the same, linear, at most
    /// [`SHADOW_GRID`] px long), the re-shading
    /// network's encoded input `reshade_input.npy` (`[1, 9, H, W]`, the paper's
    /// nine channels, see [`crate::reshade::encode_input`]; a ten-input model
    /// adds `layers.json`'s `light_origin` as its last channel), and
    /// `light.json` and `layers.json`.
    pub fn write_layers(&self, dir: &Path, stages: &Stages) -> Result<()> {
        std::fs::create_dir_all(dir).map_err(|e| Error::Write {
            path: dir.to_owned(),
            reason: e.to_string(),
        })?;
        let o = &self.object;
        let r = &self.relit;
        let s = &self.scene;
        export::save_rgb16(&o.intrinsic.albedo, &dir.join("albedo.png"))?;
        export::save_exr_rgb(&o.intrinsic.albedo, &dir.join("albedo.exr"))?;
        export::save_gray16(&o.intrinsic.shading, &dir.join("shading.png"), true)?;
        export::save_exr_gray(&o.intrinsic.shading, &dir.join("shading.exr"))?;
        export::save_exr_rgb(&o.intrinsic.shading_rgb(), &dir.join("shading_rgb.exr"))?;
        export::save_normals16(&o.normals, &dir.join("normals.png"))?;
        export::save_gray16(&o.depth, &dir.join("depth.png"), false)?;
        export::save_gray16(&o.mask, &dir.join("mask.png"), false)?;
        export::save_gray16(&r.lambertian, &dir.join("lambertian.png"), true)?;
        export::save_exr_gray(&r.lambertian, &dir.join("lambertian.exr"))?;
        export::save_gray16(&r.refined, &dir.join("refined_shading.png"), true)?;
        export::save_exr_gray(&r.refined, &dir.join("refined_shading.exr"))?;
        export::save_rgb16(&r.albedo, &dir.join("harmonized_albedo.png"))?;
        export::save_exr_rgb(&r.albedo, &dir.join("harmonized_albedo.exr"))?;
        export::save_rgb16(&r.result, &dir.join("composite.png"))?;
        export::save_rgb16(&s.intrinsic.albedo, &dir.join("bg_albedo.png"))?;
        export::save_exr_rgb(&s.intrinsic.albedo, &dir.join("bg_albedo.exr"))?;
        export::save_gray16(&s.intrinsic.shading, &dir.join("bg_shading.png"), true)?;
        export::save_exr_gray(&s.intrinsic.shading, &dir.join("bg_shading.exr"))?;
        export::save_exr_rgb(&s.intrinsic.shading_rgb(), &dir.join("bg_shading_rgb.exr"))?;
        export::save_normals16(&s.normals, &dir.join("bg_normals.png"))?;
        export::save_gray16(&s.valid, &dir.join("bg_valid.png"), false)?;
        let (cw, ch) = (self.composite.width(), self.composite.height());
        let (mw, mh) = crate::resample::fit_within(cw, ch, SHADOW_GRID);
        let (full, small) = match &self.shadow {
            Some(sh) => (sh.full_matte(cw, ch), sh.matte_over((cw, ch), (mw, mh))),
            None => (Plane::filled(cw, ch, 0.0), Plane::filled(mw, mh, 0.0)),
        };
        export::save_gray16(&full, &dir.join("shadow.png"), false)?;
        export::save_exr_gray(&small, &dir.join("shadow.exr"))?;
        let rgb = recombine(&o.intrinsic.albedo, &r.lambertian);
        let input = ReshadeInput {
            mask: &o.mask,
            rgb: &rgb,
            lambertian: &r.lambertian,
            normals: &o.normals,
            depth: &o.depth,
            origin: self.light_origin,
        };
        export::save_npy(
            &crate::reshade::encode_input(&input),
            &[1, 9, o.image.height, o.image.width],
            &dir.join("reshade_input.npy"),
        )?;
        export::save_json(&self.light.to_json(), &dir.join("light.json"))?;
        let info = LayersInfo {
            crop: o.rect,
            working_size: [o.image.width, o.image.height],
            background_size: [s.image.width, s.image.height],
            light: self.light.to_json(),
            light_origin: self.light_origin,
            shadow_rect: self.shadow.as_ref().map(|s| s.extent),
            fit_rms: s.fit.map(|f| f.rms),
            fit_valid_pixels: s.fit.map(|f| f.valid_pixels),
            albedo_edit: r.edit,
            stages: [
                stages.intrinsic.name(),
                stages.normals.name(),
                stages.depth.name(),
                stages.reshader.name(),
            ],
        };
        export::save_json(&info, &dir.join("layers.json"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{scene, SceneKind};

    #[test]
    fn light_scale_matches_the_surroundings() {
        let (w, h) = (40, 30);
        let mut mask = Plane::filled(w, h, 0.0);
        mask.set(20, 15, 1.0);
        let light = Light::new(Vec3::new(0.0, 0.5, 1.0), 0.6, 0.2);
        let normals = Normals::filled(w, h, Vec3::Z);
        let predicted = Vec3::Z.dot(light.direction) + light.ambient;
        let shading = Plane::filled(w, h, 2.0 * predicted);
        let image = Rgb::filled(w, h, [0.4; 3]);
        let albedo = Rgb::filled(w, h, [0.4 / (2.0 * predicted); 3]);
        let object = ObjectAnalysis {
            rect: Rect {
                x: 0,
                y: 0,
                width: w,
                height: h,
            },
            image,
            mask: mask.clone(),
            intrinsic: Intrinsic::grey(albedo, shading),
            normals,
            depth: Plane::filled(w, h, 0.5),
        };
        let scaled = match_light_scale(&light, &object);
        assert!((scaled.strength() - 2.0 * light.strength()).abs() < 1e-4);
        assert!((scaled.ambient - 2.0 * light.ambient).abs() < 1e-5);
        // Nothing valid around the object: unchanged.
        let dark = ObjectAnalysis {
            image: Rgb::filled(w, h, [0.0; 3]),
            ..object
        };
        assert_eq!(match_light_scale(&light, &dark), light);
    }

    #[test]
    fn override_replaces_parts() {
        let est = Light::new(Vec3::new(1.0, 0.0, 1.0), 2.0, 0.3);
        let o = LightOverride {
            direction: None,
            strength: Some(0.5),
            ambient: Some(0.1),
            ..Default::default()
        };
        let l = o.apply(est);
        assert!((l.strength() - 0.5).abs() < 1e-6);
        assert!((l.unit_direction() - est.unit_direction()).length() < 1e-6);
        assert_eq!(l.ambient, 0.1);
        let o = LightOverride {
            direction: Some(Vec3::new(0.0, 0.0, 0.7)),
            ..Default::default()
        };
        assert_eq!(o.apply(est).direction, Vec3::new(0.0, 0.0, 0.7));
        assert_eq!(LightOverride::default().apply(est), est);
        assert_eq!(
            o.origin(),
            LightOrigin::Set,
            "any override is the user's light"
        );
        let ambient_only = LightOverride {
            ambient: Some(0.3),
            ..Default::default()
        };
        assert_eq!(ambient_only.origin(), LightOrigin::Set);
        assert_eq!(LightOverride::default().origin(), LightOrigin::Estimated);
        // Colours are scaled to unit luminance and leave the origin estimated.
        let warm = LightOverride {
            color: Some([2.0, 1.0, 0.5]),
            ambient_color: Some([0.0, 0.0, 0.0]),
            ..Default::default()
        };
        let l = warm.apply(est);
        assert!((crate::color::luminance(l.color) - 1.0).abs() < 1e-5);
        assert!(l.color[0] > l.color[1] && l.color[1] > l.color[2]);
        assert_eq!(
            l.ambient_color,
            crate::light::WHITE,
            "black is no colour: white"
        );
        assert_eq!(l.direction, est.direction);
        assert_eq!(warm.origin(), LightOrigin::Estimated);
    }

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
        let object = ObjectAnalysis {
            rect: Rect {
                x: 0,
                y: 0,
                width: w,
                height: h,
            },
            image: image.clone(),
            mask: mask.clone(),
            intrinsic: Intrinsic::grey(Rgb::filled(w, h, [0.5; 3]), Plane::filled(w, h, 0.6)),
            normals: Normals::filled(w, h, Vec3::Z),
            depth: Plane::filled(w, h, 0.5),
        };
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

    #[test]
    fn with_rgb_shading_the_auto_albedo_edit_keeps_the_colour() {
        let (w, h) = (24, 16);
        let mut mask = Plane::filled(w, h, 0.0);
        for y in 4..12 {
            for x in 6..18 {
                mask.set(x, y, 1.0);
            }
        }
        // A red object in a blue room: the classical case moves its colour.
        let albedo = Rgb::from_vec(
            w,
            h,
            (0..w * h)
                .map(|i| {
                    if mask.data[i] > 0.0 {
                        [0.7, 0.2, 0.2]
                    } else {
                        [0.2, 0.3, 0.7]
                    }
                })
                .collect(),
        )
        .unwrap();
        let mut object = ObjectAnalysis {
            rect: Rect {
                x: 0,
                y: 0,
                width: w,
                height: h,
            },
            image: albedo.clone(),
            mask,
            intrinsic: Intrinsic::grey(albedo, Plane::filled(w, h, 1.0)),
            normals: Normals::filled(w, h, Vec3::Z),
            depth: Plane::filled(w, h, 0.5),
        };
        let grey = auto_albedo_edit(&StatisticsHarmonizer, &object, 1.0).unwrap();
        assert!(grey.white_balance != [1.0; 3], "{grey:?}");
        object.intrinsic.tint = Some(Rgb::filled(w, h, [1.0; 3]));
        let rgb = auto_albedo_edit(&StatisticsHarmonizer, &object, 1.0).unwrap();
        assert_eq!(rgb.white_balance, [1.0; 3]);
        assert_eq!(rgb.saturation, 1.0);
        assert_eq!((rgb.exposure, rgb.curve), (grey.exposure, grey.curve));
    }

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
