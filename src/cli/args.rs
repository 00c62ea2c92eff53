//! Flags of every subcommand, with their help texts.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};
use glam::Vec3;
use relight::infer::{BackendChoice, Slot};

/// relight: place an object from one photo into another and relight it to match.
///
/// Splits the images into albedo and shading, fits a directional + ambient
/// light to the background, renders the object's shading under that light,
/// matches its colours, and writes the composite at full resolution.
#[derive(Debug, Parser)]
#[command(name = "relight", version, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    /// Print the stages used, the fitted light and timings to stderr.
    #[arg(long, short, global = true)]
    pub verbose: bool,
    /// Inference backend for model slots: auto (ONNX Runtime when its library
    /// is found, else the built-in tract), onnxruntime, or tract.
    #[arg(long, global = true, value_name = "B", value_parser = parse_backend)]
    pub backend: Option<BackendChoice>,
    /// Model configuration file (TOML; default: the platform config folder's
    /// relight/config.toml, e.g. ~/.config/relight/config.toml).
    #[arg(long, global = true, value_name = "F")]
    pub config: Option<PathBuf>,
    /// Run an ONNX model in a slot: intrinsic, normals, depth, albedo, light
    /// or reshade. PATH `builtin` selects the built-in (the shipped network
    /// for intrinsic, normals, depth, light and reshade), `classical` the
    /// classical estimator (for light: the least-squares fit; for reshade:
    /// none). Repeatable.
    #[arg(long = "model", global = true, value_name = "SLOT=PATH", value_parser = parse_model)]
    pub models: Vec<(Slot, PathBuf)>,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Harmonize an already pasted composite (single, or a batch folder).
    Harmonize(HarmonizeArgs),
    /// Paste an object onto a background, then harmonize it.
    Compose(ComposeArgs),
    /// Estimate the light (direction, strength, ambient) of a photo.
    EstimateLight(EstimateLightArgs),
    /// Open the interactive editor (also: `relight` with no arguments).
    #[cfg(feature = "gui")]
    Gui(super::gui::GuiArgs),
    /// Show the inference backend and each model slot; --bench times the models.
    Models(super::models::ModelsArgs),
    /// Run one ONNX model on an .npy tensor and write output 0 as .npy (testing aid).
    #[command(hide = true)]
    InferNpy(super::models::InferNpyArgs),
}

/// Settings shared by the commands that decode photos.
#[derive(Debug, Args, Clone, Copy)]
pub struct CommonArgs {
    /// Long side in pixels of the working resolution of the object crop; the
    /// output is always written at the input's full resolution.
    #[arg(long, value_name = "N", default_value_t = 1024, value_parser = clap::value_parser!(u32).range(32..=8192))]
    pub max_size: u32,
    /// Decode 8/16-bit inputs with a pure power curve of this exponent (the
    /// paper used 2.2) instead of the exact sRGB curve.
    #[arg(long, value_name = "G", value_parser = parse_gamma)]
    pub gamma: Option<f32>,
    /// Share (0..1) of the object photo's fine shading (creases, contact
    /// darkening, relief finer than the normals resolve) kept on the object
    /// when it is relit; 0 relights all of its shading. Default: 0.5 with
    /// the learned intrinsic layers, 0 with the classical Retinex.
    #[arg(long, value_name = "SHARE", value_parser = parse_unit)]
    pub fine_shading: Option<f32>,
}

/// Which re-shading stage refines the object's Lambertian shading.
#[derive(Debug, Args, Clone)]
pub struct ReshadeArgs {
    /// Re-shading: `builtin` (the shipped network, the default, see
    /// assets/models/MODEL_CARD.md), `none` (Lambertian shading passed
    /// through), or an .onnx file following the reshade contract. Same as
    /// --model reshade=....
    #[arg(long, value_name = "builtin|none|PATH")]
    pub reshade: Option<PathBuf>,
}

/// Manual light settings that replace the estimate.
#[derive(Debug, Args, Clone)]
pub struct LightArgs {
    /// Light vector l = direction * strength in camera space (x right, y up,
    /// z toward the viewer), replacing the estimated one.
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_vec3, allow_hyphen_values = true)]
    pub light: Option<Vec3>,
    /// Directional strength |l|: rescales the estimated or given light vector.
    #[arg(long, value_name = "S", value_parser = parse_non_negative)]
    pub strength: Option<f32>,
    /// Ambient term c >= 0, replacing the estimated one.
    #[arg(long, value_name = "C", value_parser = parse_non_negative)]
    pub ambient: Option<f32>,
    /// Set the light's direction from where the object's shadow should fall:
    /// the shadow of its top lands DX,DY object heights from its foot (x
    /// right, y down), as with the editor's shadow tool.
    #[arg(long, value_name = "DX,DY", value_parser = parse_vec2, allow_hyphen_values = true, conflicts_with = "light")]
    pub shadow_tip: Option<[f32; 2]>,
    /// Start from the light in this record (a `light.json` written by
    /// `--light-json`, `--layers` or the editor's export): direction,
    /// strength, ambient and colours; the flags above and below still
    /// replace parts of it.
    #[arg(long, value_name = "L.json")]
    pub light_from: Option<std::path::PathBuf>,
    /// Colour of the directional light, linear R,G,B (scaled to unit
    /// luminance, so it changes the hue, not the strength), replacing the
    /// one estimated from the background's RGB shading; `white`: both
    /// colours white (the paper's colourless light).
    #[arg(long, value_name = "R,G,B|white", value_parser = parse_color_arg)]
    pub light_color: Option<ColorArg>,
    /// Colour of the ambient light, linear R,G,B (scaled to unit luminance).
    #[arg(long, value_name = "R,G,B", value_parser = parse_color)]
    pub ambient_color: Option<[f32; 3]>,
}

/// When the object casts a shadow.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ShadowSwitch {
    // (Plain comments: doc comments on the values would switch `--help` to its long layout.)
    // Where the scene shows a floor under the object (or says nothing about floors).
    Auto,
    // Always; on an assumed floor through the object's base where the scene shows none.
    On,
    // Never: pixels outside the object mask stay byte-identical.
    Off,
}

/// The object's shadow on the background.
#[derive(Debug, Args, Clone, Copy)]
pub struct ShadowArgs {
    /// The object's shadow on the background's shading: auto (where the scene
    /// shows a floor under the object), on (else on an assumed floor), off.
    /// Pixels outside the object mask and its shadow stay byte-identical.
    #[arg(long, value_name = "auto|on|off", value_enum, default_value_t = ShadowSwitch::Auto)]
    pub shadow: ShadowSwitch,
    /// How much of the directional light a fully shadowed pixel loses (0..1).
    #[arg(long, value_name = "O", default_value_t = 0.7, value_parser = parse_unit)]
    pub shadow_opacity: f32,
    /// Penumbra and contact-shadow size (0 hard .. 4 very soft; 1 default).
    #[arg(long, value_name = "S", default_value_t = 1.0, value_parser = parse_softness)]
    pub shadow_softness: f32,
}

/// Albedo harmonization settings.
#[derive(Debug, Args, Clone)]
pub struct AlbedoArgs {
    /// How far (0..1) the object's albedo colour statistics move toward the
    /// background's (white balance, tone curve, exposure, saturation).
    #[arg(long, value_name = "K", default_value_t = 0.5, value_parser = parse_unit)]
    pub albedo_strength: f32,
    /// Which parts of the edit the automatic estimate sets: all, none, or a
    /// list of white-balance, curve, exposure, saturation. Default for the
    /// built-in estimate: none with the learned intrinsic layers (the light's
    /// colour is in their shading, so the object keeps its own albedo), all
    /// with classical ones; an albedo network's estimate applies whole.
    #[arg(long, value_name = "PARTS", value_parser = parse_albedo_parts, conflicts_with_all = ["no_albedo", "albedo_edit"])]
    pub albedo_parts: Option<relight::harmonize::AlbedoParts>,
    /// Leave the object's albedo unchanged (relight only).
    #[arg(long)]
    pub no_albedo: bool,
    /// Apply this albedo edit instead of estimating one: a JSON edit, or the
    /// `layers.json` of a layer export (the editor's "Export layers" or
    /// `--layers`), whose `albedo_edit` reproduces that result's albedo.
    #[arg(long, value_name = "E.json", conflicts_with = "no_albedo")]
    pub albedo_edit: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct HarmonizeArgs {
    /// Background photo used to estimate the light (need not be aligned with the composite).
    #[arg(
        long,
        value_name = "BG",
        required_unless_present = "input_dir",
        conflicts_with = "input_dir"
    )]
    pub bg: Option<PathBuf>,
    /// The naive composite (object pasted onto the background).
    #[arg(
        long,
        value_name = "C",
        required_unless_present = "input_dir",
        conflicts_with = "input_dir"
    )]
    pub composite: Option<PathBuf>,
    /// Mask of the pasted object, same size as the composite (L, LA, RGB, RGBA; 8 or 16-bit).
    #[arg(
        long,
        value_name = "M",
        required_unless_present = "input_dir",
        conflicts_with = "input_dir"
    )]
    pub mask: Option<PathBuf>,
    /// Output image (.png keeps the composite's bit depth; .tif, .jpg, .webp, .exr).
    #[arg(
        long,
        value_name = "OUT.png",
        required_unless_present = "input_dir",
        conflicts_with = "input_dir"
    )]
    pub out: Option<PathBuf>,
    /// Batch mode: every subfolder holding bg.*, composite.* and mask.* is harmonized.
    #[arg(long, value_name = "D", requires = "output_dir")]
    pub input_dir: Option<PathBuf>,
    /// Batch mode: writes <name>.png and <name>.light.json per subfolder.
    #[arg(long, value_name = "O", requires = "input_dir")]
    pub output_dir: Option<PathBuf>,
    /// Write the light used as {"direction":[x,y,z],"strength":s,"ambient":c,
    /// "color":[r,g,b],"ambient_color":[r,g,b]}.
    #[arg(long, value_name = "L.json", conflicts_with = "input_dir")]
    pub light_json: Option<PathBuf>,
    /// Write every intermediate layer (16-bit PNG, linear EXR, JSON) into this folder.
    #[arg(long, value_name = "DIR", conflicts_with = "input_dir")]
    pub layers: Option<PathBuf>,
    #[command(flatten)]
    pub light: LightArgs,
    #[command(flatten)]
    pub albedo: AlbedoArgs,
    #[command(flatten)]
    pub reshade: ReshadeArgs,
    #[command(flatten)]
    pub shadow: ShadowArgs,
    #[command(flatten)]
    pub common: CommonArgs,
}

#[derive(Debug, Args)]
pub struct ComposeArgs {
    /// Background photo the object is placed on.
    #[arg(long, value_name = "BG")]
    pub bg: PathBuf,
    /// Object photo; its alpha channel is the cut-out unless --mask is given.
    #[arg(long, value_name = "FG")]
    pub fg: PathBuf,
    /// Mask of the object in the object photo (same size as FG).
    #[arg(long, value_name = "M")]
    pub mask: Option<PathBuf>,
    /// Centre of the object in background pixels (x right, y down).
    /// Default: centred, resting in the lower part of the frame.
    #[arg(long, value_name = "X,Y", value_parser = parse_vec2, allow_hyphen_values = true)]
    pub at: Option<[f32; 2]>,
    /// Size factor applied to the object photo. Default: the object fills at
    /// most half the background's height and width.
    #[arg(long, value_name = "S", value_parser = parse_positive)]
    pub scale: Option<f32>,
    /// Output image.
    #[arg(long, value_name = "OUT.png")]
    pub out: PathBuf,
    /// Write the light used as JSON.
    #[arg(long, value_name = "L.json")]
    pub light_json: Option<PathBuf>,
    /// Write every intermediate layer into this folder.
    #[arg(long, value_name = "DIR")]
    pub layers: Option<PathBuf>,
    #[command(flatten)]
    pub light: LightArgs,
    #[command(flatten)]
    pub albedo: AlbedoArgs,
    #[command(flatten)]
    pub reshade: ReshadeArgs,
    #[command(flatten)]
    pub shadow: ShadowArgs,
    #[command(flatten)]
    pub common: CommonArgs,
}

#[derive(Debug, Args)]
pub struct EstimateLightArgs {
    /// Photo whose light is estimated.
    #[arg(long, value_name = "BG")]
    pub image: PathBuf,
    /// Normals to use instead of the built-in estimate: a PNG storing
    /// (n + 1) / 2 linearly, same size as the image. The whole light,
    /// direction included, is then fitted to them (the light network is not
    /// used).
    #[arg(long, value_name = "N.png")]
    pub normals: Option<PathBuf>,
    /// Print the light as JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Decode with a pure power curve of this exponent instead of sRGB.
    #[arg(long, value_name = "G", value_parser = parse_gamma)]
    pub gamma: Option<f32>,
}

fn parse_backend(s: &str) -> Result<BackendChoice, String> {
    s.parse()
}

fn parse_model(s: &str) -> Result<(Slot, PathBuf), String> {
    relight::infer::config::parse_model_override(s)
}

fn parse_floats<const N: usize>(s: &str) -> Result<[f32; N], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != N {
        return Err(format!("expected {N} comma-separated numbers, got '{s}'"));
    }
    let mut out = [0.0; N];
    for (o, p) in out.iter_mut().zip(parts) {
        *o = p
            .parse::<f32>()
            .map_err(|_| format!("'{p}' is not a number"))?;
        if !o.is_finite() {
            return Err(format!("'{p}' is not finite"));
        }
    }
    Ok(out)
}

fn parse_vec3(s: &str) -> Result<Vec3, String> {
    parse_floats::<3>(s).map(Vec3::from_array)
}

fn parse_vec2(s: &str) -> Result<[f32; 2], String> {
    parse_floats::<2>(s)
}

/// `--light-color`: a colour, or white for both terms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ColorArg {
    Rgb([f32; 3]),
    White,
}

fn parse_color_arg(s: &str) -> Result<ColorArg, String> {
    if s.trim().eq_ignore_ascii_case("white") {
        Ok(ColorArg::White)
    } else {
        parse_color(s).map(ColorArg::Rgb)
    }
}

/// A light colour: three non-negative numbers, not all zero.
fn parse_color(s: &str) -> Result<[f32; 3], String> {
    let c = parse_floats::<3>(s)?;
    if c.iter().any(|&v| v < 0.0) {
        return Err(format!("'{s}': colour channels must be >= 0"));
    }
    if c.iter().all(|&v| v == 0.0) {
        return Err(format!(
            "'{s}': a light colour cannot be black (use --strength 0 or --ambient 0)"
        ));
    }
    Ok(c)
}

fn parse_number(s: &str) -> Result<f32, String> {
    let v: f32 = s
        .trim()
        .parse()
        .map_err(|_| format!("'{s}' is not a number"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("'{s}' is not finite"))
    }
}

fn parse_non_negative(s: &str) -> Result<f32, String> {
    let v = parse_number(s)?;
    if v >= 0.0 {
        Ok(v)
    } else {
        Err(format!("{v} must be >= 0"))
    }
}

fn parse_positive(s: &str) -> Result<f32, String> {
    let v = parse_number(s)?;
    if v > 0.0 && v <= 100.0 {
        Ok(v)
    } else {
        Err(format!("{v} must be in (0, 100]"))
    }
}

fn parse_unit(s: &str) -> Result<f32, String> {
    let v = parse_number(s)?;
    if (0.0..=1.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v} must be in [0, 1]"))
    }
}

fn parse_albedo_parts(s: &str) -> Result<relight::harmonize::AlbedoParts, String> {
    relight::harmonize::AlbedoParts::parse(s).map_err(|e| e.to_string())
}

fn parse_softness(s: &str) -> Result<f32, String> {
    let v = parse_number(s)?;
    if (0.0..=4.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v} must be in [0, 4]"))
    }
}

fn parse_gamma(s: &str) -> Result<f32, String> {
    let v = parse_number(s)?;
    if (0.2..=5.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("gamma {v} must be in [0.2, 5]"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn cli_is_well_formed() {
        Cli::command().debug_assert();
    }

    #[test]
    fn parsers() {
        assert_eq!(parse_vec3("1, -2,3").unwrap(), Vec3::new(1.0, -2.0, 3.0));
        assert!(parse_vec3("1,2").is_err());
        assert!(parse_vec3("1,nan,2").is_err());
        assert!(parse_gamma("9").is_err());
        assert!(parse_non_negative("-1").is_err());
    }
}
