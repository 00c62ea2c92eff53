//! Models compiled into the binary (DESIGN §3: the shipped re-shading
//! network lives in `assets/models/` and works offline).
//!
//! The project's re-shading model is trained in `training/` and exported to
//! `assets/models/reshade.onnx`; it is embedded here, checked against the
//! `reshade` contract when loaded, and run at the slot's working size.
//! It is used when asked for (`--reshade builtin`, `--model reshade=builtin`,
//! `path = "builtin"` in the config); see [`RESHADE_BY_DEFAULT`].

/// The embedded `assets/models/reshade.onnx`.
pub const RESHADE_ONNX: Option<&[u8]> = Some(include_bytes!("../../assets/models/reshade.onnx"));

/// Whether the embedded network is the default re-shader. Not yet: on the
/// held-out renders it brings the shading MSE to 73% of the Lambertian
/// input's, short of the 60% target (assets/models/MODEL_CARD.md). Until a
/// model meets the target the default stays the honest pass-through.
pub const RESHADE_BY_DEFAULT: bool = false;

/// How the embedded re-shading model is named in messages and `relight models`.
pub const RESHADE_NAME: &str = "built-in assets/models/reshade.onnx";
