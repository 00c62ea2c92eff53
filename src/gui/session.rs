//! The editor's long tasks, as plain functions run by [`super::worker::Job`]:
//! loading and analysing a background, loading an object, analysing the
//! placed object, and exporting. They report their stage and stop between
//! stages when cancelled; none touches the UI.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{bail, Context, Result};
use eframe::egui::{Color32, ColorImage};

use crate::buffer::{Plane, Rgb};
use crate::compose::{paste, paste_around, Placement};
use crate::decode::{check_mask, load_mask, load_raster};
use crate::export::{write_composite, ExportFormat};
use crate::harmonize::AlbedoEdit;
use crate::light::Light;
use crate::pipeline::{
    analyse_object, analyse_scene, cast_shadow, crop_margin, object_crop, relight, render_full,
    shadow_geometry, AlbedoMode, AnalysisStep, Harmonization, ObjectAnalysis, Options,
    SceneAnalysis, ShadowGeometry, Stages,
};
use crate::raster::Raster;
use crate::resample::{fit_within, resize_plane, resize_rgb};
use crate::reshade::NoReshade;

use super::demo;
use super::edit::Edit;
use super::panes::{grey_image, normals_image, resize_image, rgb_image, Layer};
use super::render::SrgbLut;
use super::worker::JobContext;

/// Where an input comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum Source {
    /// The built-in demo.
    Demo,
    /// A file (for an object: the image and an optional mask file).
    File {
        path: PathBuf,
        mask: Option<PathBuf>,
    },
}

/// Stages of [`load_scene`].
pub const SCENE_STAGES: &[&str] = &["decode", "decomposition", "normals", "light fit", "layers"];
/// Stages of [`load_object`].
pub const OBJECT_STAGES: &[&str] = &["decode", "mask"];
/// Stages of [`analyse_placed`].
pub const PLACE_STAGES: &[&str] = &[
    "paste",
    "decomposition",
    "normals",
    "depth",
    "resize to the crop",
    "light and shadow",
    "layers",
];
/// Stages of [`export`].
pub const EXPORT_STAGES: &[&str] = &[
    "paste",
    "decomposition",
    "normals",
    "depth",
    "relight",
    "write",
];

/// A loaded and analysed background.
pub struct SceneData {
    /// The file, `None` for the demo.
    pub path: Option<PathBuf>,
    /// Full-resolution pixels.
    pub full: Arc<Raster>,
    /// The background at display resolution, what the object is pasted onto in the editor.
    pub display: Arc<Raster>,
    /// Display pixels per full-resolution pixel (<= 1).
    pub scale: f32,
    /// The light analysis (at `Options::light_size`).
    pub analysis: Arc<SceneAnalysis>,
    /// Display brightness of the background's shading layer.
    pub shading_gain: f32,
    /// Display images of the background's layers (alike layers share one).
    pub images: HashMap<Layer, Arc<ColorImage>>,
}

impl SceneData {
    /// Display size `[w, h]`.
    #[must_use]
    pub fn display_size(&self) -> [usize; 2] {
        [self.display.width(), self.display.height()]
    }
}

/// A loaded object: the image (linear) and its soft mask, full size.
pub struct ObjectSource {
    pub path: Option<PathBuf>,
    pub mask_path: Option<PathBuf>,
    pub linear: Arc<Rgb>,
    pub mask: Arc<Plane>,
    /// The object with its mask as alpha, at most 1024 px, for the drag preview.
    pub overlay: ColorImage,
    /// A note for the user (e.g. where the mask came from).
    pub note: Option<String>,
}

/// The object analysed at one placement.
pub struct Placed {
    /// Identifies this analysis (re-shading results name it).
    pub id: u64,
    /// Placement in full-resolution background pixels.
    pub placement: Placement,
    /// The fine-shading share the analysis was made with (`Options::fine_shading`).
    pub fine_shading: Option<f32>,
    /// The analysis of the display-resolution composite's crop (`rect` in display pixels).
    pub analysis: Arc<ObjectAnalysis>,
    /// The scene's light in the crop's shading units ([`ObjectAnalysis::matched_light`]).
    pub estimate: Light,
    /// Display brightness of the crop's shading.
    pub shading_gain: f32,
    /// Whether `analysis` was made at the crop's display resolution (else at
    /// the working size and resized to it; a refinement follows).
    pub full_resolution: bool,
    /// Where the object's shadow falls from, in display pixels, or why it casts none.
    pub shadow: std::result::Result<Arc<ShadowGeometry>, crate::shadow::NoShadow>,
    /// The `analysis.rect`-sized blocks of the layers the object changes
    /// (original, composite, mask, albedo, normals, depth), to write over the
    /// scene's display images; the live preview then rewrites the crop of the
    /// ones that change with the light.
    pub images: HashMap<Layer, ColorImage>,
}

/// The `rect` of a display image (clipped to it).
#[must_use]
pub fn crop_image(img: &ColorImage, rect: crate::buffer::Rect) -> ColorImage {
    let w = img.width();
    let x1 = (rect.x + rect.width).min(w);
    let y1 = (rect.y + rect.height).min(img.height());
    let (cw, ch) = (x1.saturating_sub(rect.x), y1.saturating_sub(rect.y));
    let mut px = Vec::with_capacity(cw * ch);
    for y in rect.y..rect.y + ch {
        let row = y * w;
        px.extend_from_slice(&img.pixels[row + rect.x..row + rect.x + cw]);
    }
    ColorImage::new([cw, ch], px)
}

fn shading_gain(shading: &Plane, weight: Option<&Plane>) -> f32 {
    let mean = match weight {
        Some(w) => shading.weighted_mean(w),
        None => shading.weighted_mean(&Plane::filled(shading.width, shading.height, 1.0)),
    };
    match mean {
        Some(m) if m.is_finite() && m > 1e-4 => 0.45 / m,
        _ => 1.0,
    }
}

/// Decodes (or generates) a background and fits its light.
pub fn load_scene(
    jc: &JobContext,
    source: &Source,
    stages: &Stages,
    opts: &Options,
    display_max: usize,
    demo_size: (usize, usize),
) -> Result<SceneData> {
    jc.stage(0)?;
    let (path, full) = match source {
        Source::Demo => (None, demo::background(demo_size.0, demo_size.1)),
        Source::File { path, .. } => (Some(path.clone()), load_raster(path, opts.limits)?),
    };
    if full.width() < 8 || full.height() < 8 {
        bail!(
            "background is {}x{} pixels, too small to analyse: {}",
            full.width(),
            full.height(),
            path.as_deref().unwrap_or(Path::new("demo")).display()
        );
    }
    let linear = full.to_linear(opts.transfer);
    let (lw, lh) = fit_within(full.width(), full.height(), opts.light_size);
    let small = resize_rgb(&linear, lw, lh);
    let (dw, dh) = fit_within(full.width(), full.height(), display_max);
    let scale = dw as f32 / full.width() as f32;
    let display = if (dw, dh) == (full.width(), full.height()) {
        full.clone()
    } else {
        Raster::from_linear_u8(&resize_rgb(&linear, dw, dh), opts.transfer)
    };
    drop(linear);
    // Stages 1-3 of the job: decomposition, normals, light fit.
    let analysis = analyse_scene(stages, small, None, |step| -> Result<()> {
        jc.stage(match step {
            AnalysisStep::Decomposition => 1,
            AnalysisStep::Normals | AnalysisStep::Depth => 2,
            AnalysisStep::Light => 3,
        })?;
        Ok(())
    })?;
    jc.stage(4)?;
    let gain = shading_gain(&analysis.intrinsic.shading, None);
    let lut = SrgbLut::default();
    // Layers that start out alike share one image (nothing is copied to
    // make their textures; the live preview writes into the textures only).
    let original = Arc::new(display_image(&display, opts.transfer, &lut));
    let layer = |img: ColorImage| Arc::new(resize_image(&img, dw, dh));
    let layers = &analysis.intrinsic;
    let albedo_img = layer(rgb_image(&layers.albedo, &lut));
    let sh = layer(grey_image(&layers.shading, gain, true, &lut));
    let black = Arc::new(ColorImage::filled([dw, dh], Color32::BLACK));
    let images = HashMap::from([
        (Layer::Albedo, albedo_img.clone()),
        (Layer::HarmonizedAlbedo, albedo_img),
        (Layer::Shading, sh.clone()),
        (Layer::Lambertian, sh.clone()),
        (Layer::Refined, sh),
        (Layer::Normals, layer(normals_image(&analysis.normals))),
        (Layer::Depth, black.clone()),
        (Layer::Mask, black),
        (Layer::Composite, original.clone()),
        (Layer::Original, original),
        (
            Layer::Shadow,
            Arc::new(ColorImage::filled([dw, dh], Color32::WHITE)),
        ),
    ]);
    Ok(SceneData {
        path,
        full: Arc::new(full),
        display: Arc::new(display),
        scale,
        analysis: Arc::new(analysis),
        shading_gain: gain,
        images,
    })
}

/// A raster as a display image: its own codes when it is 8-bit sRGB (the
/// display encoding), else decoded to linear and encoded.
fn display_image(r: &Raster, transfer: crate::color::Transfer, lut: &SrgbLut) -> ColorImage {
    match (r, transfer) {
        (Raster::Rgb8(img), crate::color::Transfer::Srgb) => ColorImage::new(
            [r.width(), r.height()],
            img.pixels()
                .map(|p| Color32::from_rgb(p[0], p[1], p[2]))
                .collect(),
        ),
        _ => rgb_image(&r.to_linear(transfer), lut),
    }
}

/// Looks for `mask.*` beside an object image that has no alpha (the layout of
/// the shared examples' `foregrounds/<name>/image.png` + `mask.png`).
fn sibling_mask(image: &Path) -> Option<PathBuf> {
    let dir = image.parent()?;
    crate::decode::find_image(dir, "mask").filter(|m| m != image)
}

/// Decodes (or generates) an object and its mask.
pub fn load_object(
    jc: &JobContext,
    source: &Source,
    opts: &Options,
    demo_size: (usize, usize),
) -> Result<ObjectSource> {
    jc.stage(0)?;
    let (path, raster, mut mask_path) = match source {
        Source::Demo => (None, demo::object(demo_size.1).0, None),
        Source::File { path, mask } => (
            Some(path.clone()),
            load_raster(path, opts.limits)?,
            mask.clone(),
        ),
    };
    jc.stage(1)?;
    let mut note = None;
    let alpha = raster
        .alpha()
        .filter(|a| a.data.iter().any(|&v| v < 1.0 - 1.0 / 255.0));
    let mask = match (&mask_path, alpha, &path) {
        (Some(m), _, _) => load_mask(m, opts.limits)?,
        (None, Some(a), _) => a,
        (None, None, Some(p)) => match sibling_mask(p) {
            Some(m) => {
                note = Some(format!(
                    "object has no alpha: using the mask beside it: {}",
                    m.display()
                ));
                let mask = load_mask(&m, opts.limits)?;
                mask_path = Some(m);
                mask
            }
            None => return Err(crate::Error::NoMask { path: p.clone() }.into()),
        },
        (None, None, None) => bail!("the demo object has no alpha"),
    };
    let mask_file = mask_path
        .clone()
        .or_else(|| path.clone())
        .unwrap_or_default();
    check_mask(&mask, raster.width(), raster.height(), &mask_file)?;
    let linear = raster.to_linear(opts.transfer);
    let (ow, oh) = fit_within(linear.width, linear.height, 1024);
    let small = resize_rgb(&linear, ow, oh);
    let small_mask = resize_plane(&mask, ow, oh);
    let lut = SrgbLut::default();
    let px = small
        .data
        .iter()
        .zip(&small_mask.data)
        .map(|(p, &a)| {
            let a = (a.clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
            Color32::from_rgba_unmultiplied(lut.encode(p[0]), lut.encode(p[1]), lut.encode(p[2]), a)
        })
        .collect();
    Ok(ObjectSource {
        path,
        mask_path,
        linear: Arc::new(linear),
        mask: Arc::new(mask),
        overlay: ColorImage::new([ow, oh], px),
        note,
    })
}

/// The job stage (of [`PLACE_STAGES`] and [`EXPORT_STAGES`], which share
/// stages 1-3) an object analysis step reports as.
fn object_stage(step: AnalysisStep) -> usize {
    match step {
        AnalysisStep::Decomposition => 1,
        AnalysisStep::Normals => 2,
        AnalysisStep::Depth | AnalysisStep::Light => 3,
    }
}

/// The placement in display pixels.
#[must_use]
pub fn display_placement(p: Placement, scale: f32) -> Placement {
    Placement {
        center: [p.center[0] * scale, p.center[1] * scale],
        scale: p.scale * scale,
    }
}

/// Pastes the object at `placement` onto the display background and
/// analyses its crop: at `working` size (long side) and resized to the
/// display crop when given and the crop is larger (the quick first pass,
/// [`ObjectAnalysis::upsampled`]), else at the display resolution.
#[allow(clippy::too_many_arguments)]
pub fn analyse_placed(
    jc: &JobContext,
    id: u64,
    scene: &SceneData,
    object: &ObjectSource,
    placement: Placement,
    stages: &Stages,
    opts: &Options,
    working: Option<usize>,
) -> Result<Placed> {
    jc.stage(0)?;
    let dp = display_placement(placement, scene.scale);
    // Only the part of the display background the crop can see is pasted
    // (the crop's margin grows with the box, so the footprint's margin
    // holds the mask's): copying and scanning the whole background was
    // most of this stage.
    let Some((composite, mask, region)) = paste_around(
        &scene.display,
        &object.linear,
        &object.mask,
        dp,
        opts.transfer,
        |w, h| crop_margin(w, h, opts.margin),
    ) else {
        bail!("the object lies wholly outside the background; drag it back into the frame");
    };
    // At display resolution: the crop is analysed at the size it is shown.
    let display_opts = Options {
        max_size: usize::MAX,
        ..*opts
    };
    let mut crop = object_crop(&composite, &mask, &display_opts)
        .context("the object covers no pixel of the background at this placement")?;
    crop.rect.x += region.x;
    crop.rect.y += region.y;
    let rect = crop.rect;
    let progress = |step| -> Result<()> { Ok(jc.stage(object_stage(step))?) };
    let (analysis, full_resolution) = match working {
        Some(max) if crop.image.width.max(crop.image.height) > max => {
            let small = crop.shrunk(max);
            let quick = analyse_object(stages, small, progress)?;
            jc.stage(4)?;
            (quick.upsampled(crop), false)
        }
        _ => {
            let full = analyse_object(stages, crop, progress)?;
            jc.stage(4)?;
            (full, true)
        }
    };
    jc.stage(5)?;
    let estimate = analysis.matched_light(&scene.analysis.light);
    let display_size = (scene.display.width(), scene.display.height());
    let shadow =
        shadow_geometry(&scene.analysis.normals, display_size, &analysis, false).map(Arc::new);
    jc.stage(6)?;
    let surround = analysis.mask.map(|a| if a <= 0.0 { 1.0 } else { 0.0 });
    let gain = shading_gain(&analysis.intrinsic.shading, Some(&surround));
    let lut = SrgbLut::default();
    // Crop-sized blocks of the layers the object changes (the app writes
    // them into its textures; everything outside `rect` is the scene's).
    let a = &analysis.mask;
    let mut images = HashMap::new();
    let original = rgb_image(&analysis.image, &lut);
    images.insert(Layer::Original, original.clone());
    images.insert(Layer::Composite, original);
    images.insert(Layer::Mask, grey_image(a, 1.0, false, &lut));
    let blocks = [
        (Layer::Albedo, rgb_image(&analysis.intrinsic.albedo, &lut)),
        (Layer::Normals, normals_image(&analysis.normals)),
        (Layer::Depth, grey_image(&analysis.depth, 1.0, false, &lut)),
    ];
    for (layer, block) in blocks {
        if let Some(base) = scene.images.get(&layer) {
            images.insert(layer, blend_over(base, rect, &block, a));
        }
    }
    Ok(Placed {
        id,
        placement,
        fine_shading: opts.fine_shading,
        analysis: Arc::new(analysis),
        estimate,
        shading_gain: gain,
        full_resolution,
        shadow,
        images,
    })
}

/// The `rect` of a display image with `block` blended over it under the
/// crop's mask `a` (an object layer over the scene's, ready to upload at `rect`).
#[must_use]
pub fn blend_over(
    base: &ColorImage,
    rect: crate::buffer::Rect,
    block: &ColorImage,
    a: &Plane,
) -> ColorImage {
    let mut img = crop_image(base, rect);
    let at = crate::buffer::Rect { x: 0, y: 0, ..rect };
    blend_block(&mut img, at, block, a);
    img
}

/// `img[rect] = a block + (1 - a) img[rect]` (display values, for layer views).
pub fn blend_block(img: &mut ColorImage, rect: crate::buffer::Rect, block: &ColorImage, a: &Plane) {
    let w = img.width();
    for y in 0..rect.height {
        for x in 0..rect.width {
            let i = (rect.y + y) * w + rect.x + x;
            let j = y * rect.width + x;
            let (Some(&k), Some(&b)) = (a.data.get(j), block.pixels.get(j)) else {
                continue;
            };
            if k <= 0.0 || i >= img.pixels.len() {
                continue;
            }
            let o = img.pixels[i];
            let mix = |p: u8, q: u8| (k * f32::from(p) + (1.0 - k) * f32::from(q) + 0.5) as u8;
            img.pixels[i] =
                Color32::from_rgb(mix(b.r(), o.r()), mix(b.g(), o.g()), mix(b.b(), o.b()));
        }
    }
}

/// What to export.
#[derive(Clone, Debug, PartialEq)]
pub enum ExportTarget {
    /// The composite at full resolution.
    Composite { path: PathBuf, format: ExportFormat },
    /// Every layer (and the full-resolution composite as `relit.png`) into a folder.
    Layers { dir: PathBuf },
}

/// File the layer export writes besides [`crate::pipeline::LAYERS`].
pub const LAYERS_COMPOSITE: &str = "relit.png";

/// Everything an export needs, owned.
pub struct ExportRequest {
    pub target: ExportTarget,
    pub scene: Arc<SceneData>,
    pub object: Arc<ObjectSource>,
    pub edit: Edit,
    /// Whether the edit's light is the estimate or the user's.
    pub light_origin: crate::light::LightOrigin,
    /// The albedo edit the editor shows (applied as is, not re-estimated);
    /// `None` before the editor has shown one: the edit's controls are then
    /// resolved on the export's own analysis.
    pub albedo_edit: Option<AlbedoEdit>,
    pub stages: Stages,
    pub opts: Options,
}

impl ExportRequest {
    fn inputs(&self) -> Vec<PathBuf> {
        [&self.scene.path, &self.object.path, &self.object.mask_path]
            .into_iter()
            .flatten()
            .cloned()
            .collect()
    }
}

/// Runs the pipeline at full resolution with the editor's settings and writes
/// the result atomically. Returns the path written.
pub fn export(jc: &JobContext, req: &ExportRequest) -> Result<PathBuf> {
    let inputs = req.inputs();
    let input_refs: Vec<&Path> = inputs.iter().map(PathBuf::as_path).collect();
    match &req.target {
        ExportTarget::Composite { path, .. } => {
            crate::export::check_not_input(path, &input_refs)?;
        }
        ExportTarget::Layers { dir } => {
            for name in crate::pipeline::layer_names().chain([LAYERS_COMPOSITE]) {
                crate::export::check_not_input(&dir.join(name), &input_refs)?;
            }
        }
    }
    jc.stage(0)?;
    let t = req.opts.transfer;
    let Some((composite, mask)) = paste(
        &req.scene.full,
        &req.object.linear,
        &req.object.mask,
        req.edit.placement,
        t,
    ) else {
        bail!("the object lies wholly outside the background: nothing to export");
    };
    let crop = object_crop(&composite, &mask, &req.opts).context("the object covers no pixel")?;
    let object = analyse_object(&req.stages, crop, |step| -> Result<()> {
        Ok(jc.stage(object_stage(step))?)
    })?;
    jc.stage(4)?;
    let light = req.edit.light.light();
    let mut stages = req.stages.clone();
    if !req.edit.reshading {
        stages.reshader = Arc::new(NoReshade);
    }
    let edit = match req.albedo_edit {
        Some(e) => e,
        None => {
            let (a, error) = req.edit.albedo.albedo(stages.albedo.as_ref(), &object);
            if let Some(e) = error {
                return Err(anyhow::Error::new(e).context("the albedo estimate failed"));
            }
            a.edit
        }
    };
    let relit = relight(
        &stages,
        &object,
        &light,
        req.light_origin,
        AlbedoMode::Manual(edit),
    )?;
    let size = (composite.width(), composite.height());
    let shadow_opts = Options {
        shadow: req.edit.shadow,
        ..req.opts
    };
    let (shadow, shadow_skipped) = cast_shadow(
        &req.scene.analysis,
        &object,
        size,
        &light,
        light.colors(),
        &shadow_opts,
    );
    let out = render_full(&composite, &mask, &object, &relit, shadow.as_ref(), t);
    jc.stage(5)?;
    match &req.target {
        ExportTarget::Composite { path, format } => {
            write_composite(&out, path, *format, t)?;
            Ok(path.clone())
        }
        ExportTarget::Layers { dir } => {
            let h = Harmonization {
                composite: out,
                scene: (*req.scene.analysis).clone(),
                object,
                relit,
                light,
                light_origin: req.light_origin,
                shadow,
                shadow_skipped,
            };
            h.write_layers(dir, &stages)?;
            write_composite(
                &h.composite,
                &dir.join(LAYERS_COMPOSITE),
                ExportFormat::Png16,
                t,
            )?;
            Ok(dir.clone())
        }
    }
}
