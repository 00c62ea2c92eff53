//! Models compiled into the binary (DESIGN §3: the shipped re-shading
//! network lives in `assets/models/` and works offline).
//!
//! The project's re-shading model is trained in `training/` and exported to
//! `assets/models/reshade.onnx`. Until that file exists this is `None` and
//! the `reshade` slot's built-in is [`crate::reshade::NoReshade`]. To ship
//! it, replace the `None` below with
//! `Some(include_bytes!("../../assets/models/reshade.onnx"))`: the model is
//! then loaded (on first use of the stages), checked against the `reshade`
//! contract, run at the slot's working size, and `--model reshade=none`
//! still selects the Lambertian pass-through.

/// The embedded `assets/models/reshade.onnx`, when shipped.
pub const RESHADE_ONNX: Option<&[u8]> = None;

/// How the embedded re-shading model is named in messages and `relight models`.
pub const RESHADE_NAME: &str = "built-in assets/models/reshade.onnx";
