//! The inference configuration: backend and model slots, from a TOML file
//! (`dirs::config_dir()/relight/config.toml`, e.g.
//! `~/.config/relight/config.toml` on Linux, or `--config FILE`) and
//! `--model SLOT=PATH` overrides.
//!
//! ```toml
//! backend = "auto"                  # auto | onnxruntime | tract
//! # onnxruntime = "/opt/onnxruntime/lib/libonnxruntime.so"   # explicit library
//!
//! [models.normals]
//! path = "models/moge2_normals.onnx"  # relative to this file's folder
//! convention = "opencv"             # relight (x right, y up, z to viewer) | opencv (x right, y down, z away)
//! range = "signed"                  # signed: [-1,1] | unit: (n+1)/2 in \[0,1\]
//! input = "srgb"                    # srgb | linear: how RGB is fed
//! normalize = "none"                # none | imagenet (mean 0.485 0.456 0.406, std 0.229 0.224 0.225)
//! size = 768                        # working long side in pixels
//! multiple = 32                     # H, W padded to a multiple of this
//! tile = 0                          # > 0: run in tiles of this side ...
//! overlap = 32                      # ... overlapping by this many pixels
//! mirror = false                    # true: the object crop also runs mirrored, the two averaged
//!
//! [models.depth]
//! path = "models/depth_anything_v2_vits.onnx"
//! output = "disparity"              # disparity (larger = closer) | depth (larger = farther)
//! normalize = "imagenet"
//! multiple = 14
//! size = 518
//! normals_from_depth = true         # no normals file (and not classical): normals from this depth, not the shipped network
//! relief = 0.5                      # depth range as a fraction of the image's long side (normals from depth)
//!
//! [models.reshade]
//! path = "reshade.onnx"
//! size = 384
//! ```
//!
//! Options a slot does not use are accepted and ignored; unknown keys are
//! errors (so a typo does not silently do nothing).

use std::path::{Path, PathBuf};

use super::backend::BackendChoice;
use super::slots::Slot;
use crate::error::{Error, Result};

/// How RGB reaches a model.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum InputEncoding {
    /// sRGB-encoded values in \[0,1\], as most networks trained on photos expect.
    #[default]
    Srgb,
    /// Linear light in \[0,1\] (clamped).
    Linear,
}

/// Per-channel normalisation after encoding.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Normalization {
    /// Values as encoded.
    #[default]
    None,
    /// `(v - mean) / std` with the ImageNet statistics.
    Imagenet,
}

/// Axes of a normals model's output.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NormalsConvention {
    /// relight's camera space (DESIGN §1): x right, y up, z toward the viewer
    /// (OpenGL's camera axes; `opengl` is accepted too).
    #[default]
    #[serde(alias = "opengl")]
    Relight,
    /// OpenCV camera axes: x right, y down, z away from the viewer (into the
    /// scene). MoGe / MoGe-2 and Metric3D v2 output normals this way; they are
    /// mapped to relight's axes as `(x, -y, -z)`.
    Opencv,
}

/// Value range of a normals model's output.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NormalsRange {
    /// Components in [-1, 1].
    #[default]
    Signed,
    /// Stored as `(n + 1) / 2` in [0, 1].
    Unit,
}

/// What a depth model outputs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DepthOutput {
    /// Relative inverse depth, larger = closer (MiDaS, Depth Anything V2).
    #[default]
    Disparity,
    /// Depth, larger = farther; inverted (`1 / d`) before normalisation.
    Depth,
}

/// Settings of one slot (`[models.SLOT]`); `None` means the slot's default.
#[derive(Clone, Debug, Default, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlotConfig {
    /// The `.onnx` file; `None` (or `builtin`) for the built-in stage.
    pub path: Option<PathBuf>,
    /// Working long side in pixels (default per slot: intrinsic and normals
    /// 768, depth 518, albedo 256, light 192, reshade 256; the shipped
    /// normals network always runs at its own 256), at most 4096.
    pub size: Option<usize>,
    /// H and W are padded to a multiple of this (default 32).
    pub multiple: Option<usize>,
    /// Tile side in pixels (0 or absent: the whole working image at once).
    pub tile: Option<usize>,
    /// Tile overlap in pixels (default `tile / 8`).
    pub overlap: Option<usize>,
    /// RGB encoding of the input (intrinsic, normals, depth).
    pub input: Option<InputEncoding>,
    /// Input normalisation (intrinsic, normals, depth).
    pub normalize: Option<Normalization>,
    /// Output axes (normals).
    pub convention: Option<NormalsConvention>,
    /// Output range (normals).
    pub range: Option<NormalsRange>,
    /// Output meaning (depth).
    pub output: Option<DepthOutput>,
    /// Derive normals from this depth model when the normals slot has no model (depth).
    pub normals_from_depth: Option<bool>,
    /// Depth range as a fraction of the long side when deriving normals (depth, default 0.5).
    pub relief: Option<f32>,
    /// Also run the object crop mirrored and average the two normals (normals;
    /// default on for the shipped network, off for a model file).
    pub mirror: Option<bool>,
}

impl SlotConfig {
    /// The working long side.
    #[must_use]
    pub fn size_or(&self, slot: Slot) -> usize {
        self.size.unwrap_or(slot.default_size())
    }

    /// The padding multiple.
    #[must_use]
    pub fn multiple_or(&self, slot: Slot) -> usize {
        self.multiple.unwrap_or(slot.default_multiple()).max(1)
    }

    /// The tile side (0: no tiling).
    #[must_use]
    pub fn tile_or_zero(&self) -> usize {
        self.tile.unwrap_or(0)
    }

    /// The tile overlap.
    #[must_use]
    pub fn overlap_or(&self) -> usize {
        self.overlap.unwrap_or(self.tile_or_zero() / 8)
    }

    fn check(&self, slot: Slot) -> std::result::Result<(), String> {
        if let Some(s) = self.size {
            if !(16..=4096).contains(&s) {
                return Err(format!("models.{slot}.size = {s} must be in [16, 4096]"));
            }
        }
        if let Some(m) = self.multiple {
            if !(1..=256).contains(&m) {
                return Err(format!("models.{slot}.multiple = {m} must be in [1, 256]"));
            }
        }
        if let Some(t) = self.tile {
            if t != 0 && !(32..=4096).contains(&t) {
                return Err(format!(
                    "models.{slot}.tile = {t} must be 0 or in [32, 4096]"
                ));
            }
            if let Some(o) = self.overlap {
                if t != 0 && o * 2 >= t {
                    return Err(format!(
                        "models.{slot}.overlap = {o} must be less than half the tile ({t})"
                    ));
                }
            }
        }
        if let Some(r) = self.relief {
            if !(r.is_finite() && r > 0.0 && r <= 10.0) {
                return Err(format!("models.{slot}.relief = {r} must be in (0, 10]"));
            }
        }
        Ok(())
    }
}

/// The `[models]` table.
#[derive(Clone, Debug, Default, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Models {
    pub intrinsic: Option<SlotConfig>,
    pub normals: Option<SlotConfig>,
    pub depth: Option<SlotConfig>,
    #[serde(alias = "albedo-harmonizer")]
    pub albedo: Option<SlotConfig>,
    pub light: Option<SlotConfig>,
    #[serde(alias = "reshader")]
    pub reshade: Option<SlotConfig>,
}

/// The whole configuration.
#[derive(Clone, Debug, Default, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Backend (overridden by `--backend`).
    pub backend: Option<BackendChoice>,
    /// An explicit ONNX Runtime library, tried after `ORT_DYLIB_PATH`.
    pub onnxruntime: Option<PathBuf>,
    /// Per-slot settings.
    #[serde(default)]
    pub models: Models,
    /// The file this was read from, `None` for defaults.
    #[serde(skip)]
    pub source: Option<PathBuf>,
}

/// What a slot runs, from its `path` value.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ModelChoice {
    /// The built-in stage (no `path`, or `path = "builtin"`): the embedded
    /// network where one ships (`normals`, `reshade`: [`super::builtin`]),
    /// else the classical estimator.
    Builtin,
    /// `path = "classical"` (or `"none"`): the classical estimator, never a
    /// network; for `reshade`, the Lambertian pass-through.
    Passthrough,
    /// An `.onnx` file.
    File(PathBuf),
}

/// Whether a `path` value is one of the keywords `builtin`, `built-in`,
/// `classical`, `none`.
#[must_use]
pub fn is_builtin(path: &Path) -> bool {
    matches!(
        path.to_str().map(str::to_ascii_lowercase).as_deref(),
        Some("builtin" | "built-in" | "classical" | "none" | "")
    )
}

fn choice_of(path: Option<&Path>) -> ModelChoice {
    match path {
        None => ModelChoice::Builtin,
        Some(p) => match p.to_str().map(str::to_ascii_lowercase).as_deref() {
            Some("builtin" | "built-in" | "") => ModelChoice::Builtin,
            Some("none" | "classical") => ModelChoice::Passthrough,
            _ => ModelChoice::File(p.to_owned()),
        },
    }
}

impl Config {
    /// The platform's default configuration file
    /// (`dirs::config_dir()/relight/config.toml`).
    #[must_use]
    pub fn default_path() -> Option<PathBuf> {
        dirs::config_dir().map(|d| d.join("relight").join("config.toml"))
    }

    /// Parses TOML `text`; relative paths resolve against `base` (the file's folder).
    pub fn parse(text: &str, source: &Path) -> Result<Self> {
        let err = |reason: String| Error::Config {
            path: source.to_owned(),
            reason,
        };
        let mut cfg: Config = toml::from_str(text)
            .map_err(|e| err(e.to_string().replace('\n', " ").trim().to_string()))?;
        let base = source.parent().map(Path::to_owned).unwrap_or_default();
        for slot in Slot::ALL {
            if let Some(sc) = cfg.slot_mut(slot) {
                sc.check(slot).map_err(err)?;
                if let Some(p) = &sc.path {
                    if p.is_relative() && !is_builtin(p) {
                        sc.path = Some(base.join(p));
                    }
                }
            }
        }
        if let Some(p) = &cfg.onnxruntime {
            if p.is_relative() {
                cfg.onnxruntime = Some(base.join(p));
            }
        }
        cfg.source = Some(source.to_owned());
        Ok(cfg)
    }

    /// Reads `path` (an explicit `--config`: it must exist).
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::Config {
            path: path.to_owned(),
            reason: if path.is_dir() {
                "path is a folder, not a TOML file".into()
            } else {
                format!("cannot read ({e})")
            },
        })?;
        Self::parse(&text, path)
    }

    /// `explicit` when given, else the default file when it exists, else defaults.
    pub fn load_or_default(explicit: Option<&Path>) -> Result<Self> {
        if let Some(p) = explicit {
            return Self::load(p);
        }
        match Self::default_path() {
            Some(p) if p.is_file() => Self::load(&p),
            _ => Ok(Self::default()),
        }
    }

    fn slot_mut(&mut self, slot: Slot) -> Option<&mut SlotConfig> {
        match slot {
            Slot::Intrinsic => self.models.intrinsic.as_mut(),
            Slot::Normals => self.models.normals.as_mut(),
            Slot::Depth => self.models.depth.as_mut(),
            Slot::Albedo => self.models.albedo.as_mut(),
            Slot::Light => self.models.light.as_mut(),
            Slot::Reshade => self.models.reshade.as_mut(),
        }
    }

    /// The settings of `slot` (defaults when absent).
    #[must_use]
    pub fn slot(&self, slot: Slot) -> SlotConfig {
        let s = match slot {
            Slot::Intrinsic => &self.models.intrinsic,
            Slot::Normals => &self.models.normals,
            Slot::Depth => &self.models.depth,
            Slot::Albedo => &self.models.albedo,
            Slot::Light => &self.models.light,
            Slot::Reshade => &self.models.reshade,
        };
        s.clone().unwrap_or_default()
    }

    /// The model file of `slot`, `None` for the built-in.
    #[must_use]
    pub fn model_path(&self, slot: Slot) -> Option<PathBuf> {
        match self.choice(slot) {
            ModelChoice::File(p) => Some(p),
            _ => None,
        }
    }

    /// What `slot` runs.
    #[must_use]
    pub fn choice(&self, slot: Slot) -> ModelChoice {
        let settings = self.slot(slot);
        let path = settings.path.as_deref();
        if path.is_none() && !super::builtin::on_by_default(slot) {
            return ModelChoice::Passthrough;
        }
        choice_of(path)
    }

    /// Applies `--model SLOT=PATH` (`PATH` = `builtin` selects the slot's
    /// default, `classical` or `none` the classical estimator).
    pub fn set_model(&mut self, slot: Slot, path: PathBuf) {
        let entry = match slot {
            Slot::Intrinsic => &mut self.models.intrinsic,
            Slot::Normals => &mut self.models.normals,
            Slot::Depth => &mut self.models.depth,
            Slot::Albedo => &mut self.models.albedo,
            Slot::Light => &mut self.models.light,
            Slot::Reshade => &mut self.models.reshade,
        };
        entry.get_or_insert_with(SlotConfig::default).path = Some(path);
    }
}

/// Parses `SLOT=PATH` (the `--model` flag).
pub fn parse_model_override(s: &str) -> std::result::Result<(Slot, PathBuf), String> {
    let Some((slot, path)) = s.split_once('=') else {
        return Err(format!("expected SLOT=PATH, got '{s}'"));
    };
    let slot: Slot = slot.parse()?;
    if path.trim().is_empty() {
        return Err(format!("no model path after '{slot}='"));
    }
    Ok((slot, PathBuf::from(path)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_documented_example() {
        let text = r#"
backend = "tract"
[models.normals]
path = "m/normals.onnx"
convention = "opencv"
range = "unit"
normalize = "imagenet"
mirror = true
[models.depth]
path = "/abs/depth.onnx"
multiple = 14
output = "depth"
normals_from_depth = true
[models.reshader]
path = "builtin"
"#;
        let cfg = Config::parse(text, Path::new("/etc/relight/config.toml")).unwrap();
        assert_eq!(cfg.backend, Some(BackendChoice::Tract));
        let n = cfg.slot(Slot::Normals);
        assert_eq!(n.path, Some(PathBuf::from("/etc/relight/m/normals.onnx")));
        assert_eq!(n.convention, Some(NormalsConvention::Opencv));
        assert_eq!(n.range, Some(NormalsRange::Unit));
        assert_eq!(n.mirror, Some(true));
        assert_eq!(cfg.slot(Slot::Depth).multiple_or(Slot::Depth), 14);
        assert_eq!(cfg.model_path(Slot::Reshade), None);
        assert_eq!(cfg.model_path(Slot::Intrinsic), None);
    }

    #[test]
    fn rejects_typos_and_bad_values() {
        let p = Path::new("c.toml");
        let e = Config::parse("[models.normals]\nconvetion = \"opencv\"", p).unwrap_err();
        assert!(e.to_string().contains("c.toml"), "{e}");
        assert!(Config::parse("[models.shading]\npath = \"x\"", p).is_err());
        assert!(Config::parse("backend = \"cuda\"", p).is_err());
        assert!(Config::parse("[models.reshade]\nsize = 1", p).is_err());
        assert!(Config::parse("[models.reshade]\ntile = 64\noverlap = 40", p).is_err());
        assert!(Config::parse("not toml at all [", p).is_err());
    }

    #[test]
    fn model_overrides() {
        let (slot, path) = parse_model_override("reshader=/m/r.onnx").unwrap();
        assert_eq!((slot, path), (Slot::Reshade, PathBuf::from("/m/r.onnx")));
        assert!(parse_model_override("reshade").is_err());
        assert!(parse_model_override("foo=x").is_err());
        assert!(parse_model_override("depth=").is_err());
        let mut cfg = Config::default();
        cfg.set_model(Slot::Depth, PathBuf::from("d.onnx"));
        assert_eq!(cfg.model_path(Slot::Depth), Some(PathBuf::from("d.onnx")));
    }
}
