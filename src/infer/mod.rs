//! Neural inference (DESIGN §3): ONNX models in six pluggable slots, run by
//! ONNX Runtime when its library is found and by the pure-Rust tract
//! backend otherwise.
//!
//! - [`backend`]: chooses and starts the backend once per process
//!   (`--backend auto|onnxruntime|tract`), and says which runs
//!   ([`backend_label`]).
//! - [`ep`]: execution providers (CUDA, CoreML, DirectML) behind cargo features.
//! - [`session`]: one loaded model, its declared tensors and a forward pass;
//!   [`tract`]: how the tract backend runs it (a plan per input shape).
//! - [`slots`]: the slots (`intrinsic`, `normals`, `depth`, `albedo`,
//!   `light`, `reshade`) and their I/O contracts, checked when a model loads.
//! - [`config`]: the TOML configuration and `--model SLOT=PATH`.
//! - [`adapters`]: DESIGN §1 buffers to and from each slot's tensors, at a
//!   working size, padded and optionally tiled ([`tiling`]).
//! - [`fallback`]: a failing model falls back to the classical stage with a warning.
//! - [`stages`]: [`build_stages`], the `Stages` for a configuration.
//! - [`builtin`]: models embedded in the binary (the shipped intrinsic, normals, depth, light and re-shading networks).
//! - [`mod@bench`], [`npy`]: forward timings, and `.npy` input for `relight infer-npy`.
//!
//! A front end does:
//!
//! ```no_run
//! use relight::infer::{build_stages, config::Config};
//! let cfg = Config::load_or_default(None)?;
//! let setup = build_stages(&cfg, None);
//! for w in setup.warnings.drain() {
//!     eprintln!("warning: {w}");
//! }
//! eprintln!("inference: {}", relight::infer::backend_label());
//! // ... relight::pipeline::harmonize(&setup.stages, ...)
//! # Ok::<(), relight::Error>(())
//! ```

pub mod adapters;
pub mod backend;
pub mod bench;
pub mod builtin;
pub mod config;
pub mod ep;
pub mod fallback;
pub mod npy;
pub mod session;
pub mod slots;
pub mod stages;
pub mod tiling;
pub mod tract;

use std::path::Path;

pub use backend::{backend_label, BackendChoice, BackendInfo, BackendKind};
pub use config::Config;
pub use fallback::Warnings;
pub use session::Model;
pub use slots::Slot;
pub use stages::{build_stages, SlotStatus, StageSetup};

use crate::error::Result;

/// Runs `model` once on the `.npy` tensor `input` (float32, any shape the
/// model takes) and writes output 0 to `output` as `.npy`: no adapter, no
/// padding. For comparing backends and checking exported models.
pub fn run_npy(model: &Path, input: &Path, output: &Path) -> Result<()> {
    let (shape, data) = npy::load_npy(input)?;
    let m = Model::load(model)?;
    let (out_shape, out) = m.run(&data, &shape)?;
    crate::export::save_npy(&out, &out_shape, output)
}
