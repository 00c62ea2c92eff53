//! relight: illumination-aware compositing by intrinsic harmonization
//! (Careaga, Miangoleh, Aksoy, SIGGRAPH Asia 2023).
//!
//! The pipeline splits images into albedo and shading ([`intrinsic`]), fits a
//! directional + ambient light to the background ([`light`]), renders Lambertian
//! shading for the object ([`shading`]), refines it ([`reshade`]), casts its shadow ([`shadow`]), matches the
//! object's albedo colours ([`harmonize`]) and recombines at full resolution
//! ([`compose`], [`output`]). [`pipeline`] runs the stages in order; the CLI and
//! the editor are thin front ends over it. [`infer`] runs ONNX models in the
//! learned stages' slots (ONNX Runtime when present, tract otherwise).

pub mod buffer;
pub mod color;
pub mod compose;
pub mod decode;
pub mod depth;
pub mod edit;
pub mod error;
pub mod export;
pub mod filter;
pub mod fine_shading;
#[cfg(feature = "gui")]
pub mod gui;
pub mod harmonize;
pub mod infer;
pub mod intrinsic;
pub mod light;
pub mod normals;
pub mod output;
pub mod pipeline;
pub mod poisson;
pub mod project;
pub mod raster;
pub mod resample;
pub mod reshade;
pub mod shading;
pub mod shadow;
pub mod synthetic;

pub use error::{Error, Result};
