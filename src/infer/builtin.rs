//! Models compiled into the binary (DESIGN §3: the shipped re-shading
//! network lives in `assets/models/` and works offline).
//!
//! The project's re-shading model is trained in `training/` and exported to
//! `assets/models/reshade.onnx`; it is embedded here, checked against the
//! `reshade` contract when loaded, and run at the slot's working size.
//! It is the default re-shader ([`RESHADE_BY_DEFAULT`]); `--reshade none`
//! (or `--model reshade=none`, `path = "none"`) turns it off.

/// The embedded `assets/models/reshade.onnx`.
pub const RESHADE_ONNX: Option<&[u8]> = Some(include_bytes!("../../assets/models/reshade.onnx"));

/// Whether the embedded network is the default re-shader. Yes since the
/// third model: on the held-out test renders it brings the shading MSE to
/// 59.8% of the Lambertian input's (target <= 60%) and moves the objects'
/// shading level on the shared real photos by a median factor of 0.83
/// (assets/models/MODEL_CARD.md, training/real_check.py).
pub const RESHADE_BY_DEFAULT: bool = true;

/// How the embedded re-shading model is named in messages and `relight models`.
pub const RESHADE_NAME: &str = "built-in assets/models/reshade.onnx";
