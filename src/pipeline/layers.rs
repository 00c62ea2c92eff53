//! The layer export (`--layers`, the editor's "Export layers"): one table
//! names every file and says how it is written, so the list the front ends
//! check against their inputs is the list that is written.

use std::path::Path;

use crate::buffer::{Plane, Rect};
use crate::compose::recombine;
use crate::error::{Error, Result};
use crate::export;
use crate::harmonize::AlbedoEdit;
use crate::light::LightOrigin;
use crate::resample::fit_within;
use crate::reshade::ReshadeInput;

use super::{Harmonization, Stages, SHADOW_GRID};

/// What a layer file is written from.
pub struct LayerSource<'a> {
    pub harmonization: &'a Harmonization,
    pub stages: &'a Stages,
}

/// One file of the layer export.
pub struct LayerFile {
    /// File name inside the layer folder.
    pub name: &'static str,
    write: fn(&LayerSource<'_>, &Path) -> Result<()>,
}

/// Every file [`Harmonization::write_layers`] writes, in order. Object
/// layers are at working resolution, background layers at the light's
/// analysis size: 16-bit PNG (colour and shading sRGB-encoded, normals
/// `(n+1)/2`, depth and mask linear), albedo and shading also as linear EXR;
/// `shadow.png` is the shadow's occlusion matte at the composite's full
/// resolution (16-bit, 0 = untouched) and `shadow.exr` the same, linear, at
/// most [`SHADOW_GRID`] px long; `reshade_input.npy` is the re-shading
/// network's encoded input (`[1, 9, H, W]`, the paper's nine channels, see
/// [`crate::reshade::encode_input`]; a ten-input model adds `layers.json`'s
/// `light_origin` as its last channel).
#[rustfmt::skip]
pub const LAYERS: &[LayerFile] = &[
    LayerFile { name: "albedo.png", write: |s, p| export::save_rgb16(&s.harmonization.object.intrinsic.albedo, p) },
    LayerFile { name: "albedo.exr", write: |s, p| export::save_exr_rgb(&s.harmonization.object.intrinsic.albedo, p) },
    LayerFile { name: "shading.png", write: |s, p| export::save_gray16(&s.harmonization.object.intrinsic.shading, p, true) },
    LayerFile { name: "shading.exr", write: |s, p| export::save_exr_gray(&s.harmonization.object.intrinsic.shading, p) },
    LayerFile { name: "shading_rgb.exr", write: |s, p| export::save_exr_rgb(&s.harmonization.object.intrinsic.shading_rgb(), p) },
    LayerFile { name: "normals.png", write: |s, p| export::save_normals16(&s.harmonization.object.normals, p) },
    LayerFile { name: "depth.png", write: |s, p| export::save_gray16(&s.harmonization.object.depth, p, false) },
    LayerFile { name: "mask.png", write: |s, p| export::save_gray16(&s.harmonization.object.mask, p, false) },
    LayerFile { name: "lambertian.png", write: |s, p| export::save_gray16(&s.harmonization.relit.lambertian, p, true) },
    LayerFile { name: "lambertian.exr", write: |s, p| export::save_exr_gray(&s.harmonization.relit.lambertian, p) },
    LayerFile { name: "refined_shading.png", write: |s, p| export::save_gray16(&s.harmonization.relit.refined, p, true) },
    LayerFile { name: "refined_shading.exr", write: |s, p| export::save_exr_gray(&s.harmonization.relit.refined, p) },
    LayerFile { name: "harmonized_albedo.png", write: |s, p| export::save_rgb16(&s.harmonization.relit.albedo, p) },
    LayerFile { name: "harmonized_albedo.exr", write: |s, p| export::save_exr_rgb(&s.harmonization.relit.albedo, p) },
    LayerFile { name: "composite.png", write: |s, p| export::save_rgb16(&s.harmonization.relit.result, p) },
    LayerFile { name: "bg_albedo.png", write: |s, p| export::save_rgb16(&s.harmonization.scene.intrinsic.albedo, p) },
    LayerFile { name: "bg_albedo.exr", write: |s, p| export::save_exr_rgb(&s.harmonization.scene.intrinsic.albedo, p) },
    LayerFile { name: "bg_shading.png", write: |s, p| export::save_gray16(&s.harmonization.scene.intrinsic.shading, p, true) },
    LayerFile { name: "bg_shading.exr", write: |s, p| export::save_exr_gray(&s.harmonization.scene.intrinsic.shading, p) },
    LayerFile { name: "bg_shading_rgb.exr", write: |s, p| export::save_exr_rgb(&s.harmonization.scene.intrinsic.shading_rgb(), p) },
    LayerFile { name: "bg_normals.png", write: |s, p| export::save_normals16(&s.harmonization.scene.normals, p) },
    LayerFile { name: "bg_valid.png", write: |s, p| export::save_gray16(&s.harmonization.scene.valid, p, false) },
    LayerFile { name: "shadow.png", write: write_shadow_full },
    LayerFile { name: "shadow.exr", write: write_shadow_grid },
    LayerFile { name: "reshade_input.npy", write: write_reshade_input },
    LayerFile { name: "light.json", write: |s, p| export::save_json(&s.harmonization.light.to_json(), p) },
    LayerFile { name: "layers.json", write: write_info },
];

/// The names of every file of the layer export ([`LAYERS`]), for front ends
/// to check against inputs and outputs before any work.
pub fn layer_names() -> impl Iterator<Item = &'static str> {
    LAYERS.iter().map(|l| l.name)
}

fn write_shadow_full(s: &LayerSource<'_>, path: &Path) -> Result<()> {
    let h = s.harmonization;
    let (w, ht) = (h.composite.width(), h.composite.height());
    let matte = match &h.shadow {
        Some(sh) => sh.full_matte(w, ht),
        None => Plane::filled(w, ht, 0.0),
    };
    export::save_gray16(&matte, path, false)
}

fn write_shadow_grid(s: &LayerSource<'_>, path: &Path) -> Result<()> {
    let h = s.harmonization;
    let (w, ht) = (h.composite.width(), h.composite.height());
    let (mw, mh) = fit_within(w, ht, SHADOW_GRID);
    let matte = match &h.shadow {
        Some(sh) => sh.matte_over((w, ht), (mw, mh)),
        None => Plane::filled(mw, mh, 0.0),
    };
    export::save_exr_gray(&matte, path)
}

fn write_reshade_input(s: &LayerSource<'_>, path: &Path) -> Result<()> {
    let (o, r) = (&s.harmonization.object, &s.harmonization.relit);
    let rgb = recombine(&o.intrinsic.albedo, &r.lambertian);
    let input = ReshadeInput {
        mask: &o.mask,
        rgb: &rgb,
        lambertian: &r.lambertian,
        normals: &o.normals,
        depth: &o.depth,
        origin: s.harmonization.light_origin,
    };
    export::save_npy(
        &crate::reshade::encode_input(&input),
        &[1, 9, o.image.height, o.image.width],
        path,
    )
}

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

fn write_info(s: &LayerSource<'_>, path: &Path) -> Result<()> {
    let h = s.harmonization;
    let (o, sc) = (&h.object, &h.scene);
    let info = LayersInfo {
        crop: o.rect,
        working_size: [o.image.width, o.image.height],
        background_size: [sc.image.width, sc.image.height],
        light: h.light.to_json(),
        light_origin: h.light_origin,
        shadow_rect: h.shadow.as_ref().map(|s| s.extent),
        fit_rms: sc.fit.map(|f| f.rms),
        fit_valid_pixels: sc.fit.map(|f| f.valid_pixels),
        albedo_edit: h.relit.edit,
        stages: [
            s.stages.intrinsic.name(),
            s.stages.normals.name(),
            s.stages.depth.name(),
            s.stages.reshader.name(),
        ],
    };
    export::save_json(&info, path)
}

impl Harmonization {
    /// Writes every layer of [`LAYERS`] into `dir` (created if missing).
    pub fn write_layers(&self, dir: &Path, stages: &Stages) -> Result<()> {
        std::fs::create_dir_all(dir).map_err(|e| Error::Write {
            path: dir.to_owned(),
            reason: e.to_string(),
        })?;
        let source = LayerSource {
            harmonization: self,
            stages,
        };
        for layer in LAYERS {
            (layer.write)(&source, &dir.join(layer.name))?;
        }
        Ok(())
    }
}
