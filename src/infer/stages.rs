//! Building the pipeline's [`Stages`] from the configuration: each slot
//! with a model gets its adapter wrapped in a [`Fallback`] to the built-in;
//! a model that cannot be loaded or breaks its contract leaves the
//! built-in in place and a warning. Used by the CLI and the editor alike.

use std::path::PathBuf;
use std::sync::Arc;

use super::adapters::albedo::OnnxHarmonizer;
use super::adapters::depth::{DepthNormals, OnnxDepth, DEFAULT_RELIEF};
use super::adapters::intrinsic::OnnxIntrinsic;
use super::adapters::normals::OnnxNormals;
use super::adapters::reshade::OnnxReshader;
use super::adapters::Runner;
use super::backend::{self, BackendChoice};
use super::builtin;
use super::config::{Config, ModelChoice};
use super::fallback::{Fallback, Warnings};
use super::session::Model;
use super::slots::Slot;
use crate::depth::DepthEstimator;
use crate::intrinsic::IntrinsicEstimator;
use crate::normals::NormalsEstimator;
use crate::pipeline::{AlbedoHarmonizer, Stages};
use crate::reshade::Reshader;

/// What one slot runs after [`build_stages`].
#[derive(Clone, Debug)]
pub struct SlotStatus {
    /// The slot.
    pub slot: Slot,
    /// The stage's name as the pipeline reports it.
    pub stage: String,
    /// The configured model (file, or the embedded built-in's name), if any.
    pub model_source: Option<PathBuf>,
    /// The model, when it loaded (even if it then broke the contract: see `error`).
    pub model: Option<Arc<Model>>,
    /// Why the configured model is not used.
    pub error: Option<String>,
}

/// The stages, what each slot runs, and the warnings so far (load-time
/// ones now; run-time fallbacks are appended as they happen).
#[derive(Clone)]
pub struct StageSetup {
    /// The stages to hand to the pipeline.
    pub stages: Stages,
    /// Shared warning log (drain it after each job).
    pub warnings: Warnings,
    /// One entry per slot, in [`Slot::ALL`] order.
    pub slots: Vec<SlotStatus>,
}

/// The backend to use: `--backend` when given, else the config's, else `auto`.
#[must_use]
pub fn backend_choice(cfg: &Config, flag: Option<BackendChoice>) -> BackendChoice {
    flag.or(cfg.backend).unwrap_or_default()
}

/// Whether any slot needs the inference backend.
#[must_use]
pub fn needs_backend(cfg: &Config) -> bool {
    Slot::ALL
        .iter()
        .any(|&s| matches!(cfg.choice(s), ModelChoice::File(_)))
        || (builtin::RESHADE_ONNX.is_some() && cfg.choice(Slot::Reshade) == ModelChoice::Builtin)
}

/// Builds the stages for `cfg` (backend started only when a slot needs it).
/// Never fails: every problem becomes a warning and the built-in stage.
#[must_use]
pub fn build_stages(cfg: &Config, backend_flag: Option<BackendChoice>) -> StageSetup {
    let warnings = Warnings::default();
    let builtins = Stages::default();
    let mut stages = builtins.clone();
    let mut slots: Vec<SlotStatus> = Slot::ALL
        .iter()
        .map(|&slot| SlotStatus {
            slot,
            stage: String::new(),
            model_source: None,
            model: None,
            error: None,
        })
        .collect();
    let backend_ok = if needs_backend(cfg) {
        match backend::init(
            backend_choice(cfg, backend_flag),
            cfg.onnxruntime.as_deref(),
        ) {
            Ok(_) => true,
            Err(e) => {
                warnings.push(format!("{e}; every stage uses its built-in"));
                false
            }
        }
    } else {
        false
    };

    // Loads a slot's model file: Some(runner), or None with the reason recorded.
    let load = |slot: Slot, status: &mut SlotStatus| -> Option<Runner> {
        let ModelChoice::File(path) = cfg.choice(slot) else {
            return None;
        };
        status.model_source = Some(path.clone());
        if !backend_ok {
            status.error = Some("no inference backend".into());
            return None;
        }
        bind(slot, Model::load(&path), cfg, status, &warnings)
    };

    if let Some(r) = load(Slot::Intrinsic, &mut slots[0]) {
        let m: Arc<dyn IntrinsicEstimator> =
            Arc::new(OnnxIntrinsic::new(r, &cfg.slot(Slot::Intrinsic)));
        stages.intrinsic = Arc::new(Fallback::new(
            m,
            Arc::clone(&builtins.intrinsic),
            "intrinsic",
            warnings.clone(),
        ));
    }
    let depth_model = load(Slot::Depth, &mut slots[2])
        .map(|r| Arc::new(OnnxDepth::new(r, &cfg.slot(Slot::Depth))));
    if let Some(d) = &depth_model {
        let m: Arc<dyn DepthEstimator> = Arc::clone(d) as Arc<dyn DepthEstimator>;
        stages.depth = Arc::new(Fallback::new(
            m,
            Arc::clone(&builtins.depth),
            "depth",
            warnings.clone(),
        ));
    }
    let normals_model: Option<Arc<dyn NormalsEstimator>> = match load(Slot::Normals, &mut slots[1])
    {
        Some(r) => Some(Arc::new(OnnxNormals::new(r, &cfg.slot(Slot::Normals)))),
        None => {
            let dc = cfg.slot(Slot::Depth);
            match (&depth_model, dc.normals_from_depth) {
                (Some(d), Some(true)) if slots[1].model_source.is_none() => Some(Arc::new(
                    DepthNormals::new(Arc::clone(d), dc.relief.unwrap_or(DEFAULT_RELIEF)),
                )),
                _ => None,
            }
        }
    };
    if let Some(m) = normals_model {
        stages.normals = Arc::new(Fallback::new(
            m,
            Arc::clone(&builtins.normals),
            "normals",
            warnings.clone(),
        ));
    }
    if let Some(r) = load(Slot::Albedo, &mut slots[3]) {
        let m: Arc<dyn AlbedoHarmonizer> = Arc::new(OnnxHarmonizer::new(r));
        stages.albedo = Arc::new(Fallback::new(
            m,
            Arc::clone(&builtins.albedo),
            "albedo",
            warnings.clone(),
        ));
    }
    // Re-shading: the configured file, else (when it is absent or failed to
    // load, and not `none`) the embedded network, else the pass-through.
    let mut reshade = load(Slot::Reshade, &mut slots[4]);
    if reshade.is_none() && cfg.choice(Slot::Reshade) != ModelChoice::Passthrough {
        if let Some(bytes) = builtin::RESHADE_ONNX {
            let name = PathBuf::from(builtin::RESHADE_NAME);
            let status = &mut slots[4];
            if status.model_source.is_none() {
                status.model_source = Some(name.clone());
            }
            if backend_ok {
                reshade = bind(
                    Slot::Reshade,
                    Model::from_bytes(bytes, &name),
                    cfg,
                    status,
                    &warnings,
                );
            }
        }
    }
    if let Some(r) = reshade {
        let m: Arc<dyn Reshader> = Arc::new(OnnxReshader::new(r));
        stages.reshader = Arc::new(Fallback::new(
            m,
            Arc::clone(&builtins.reshader),
            "reshade",
            warnings.clone(),
        ));
    }
    for status in &mut slots {
        status.stage = match status.slot {
            Slot::Intrinsic => stages.intrinsic.name(),
            Slot::Normals => stages.normals.name(),
            Slot::Depth => stages.depth.name(),
            Slot::Albedo => stages.albedo.name(),
            Slot::Reshade => stages.reshader.name(),
        }
        .to_string();
    }
    StageSetup {
        stages,
        warnings,
        slots,
    }
}

/// Checks a loaded (or failed) model against `slot`'s contract; records the
/// model and any error in `status`, and a warning when it cannot be used.
fn bind(
    slot: Slot,
    model: crate::Result<Model>,
    cfg: &Config,
    status: &mut SlotStatus,
    warnings: &Warnings,
) -> Option<Runner> {
    let runner = model.and_then(|m| {
        let m = Arc::new(m);
        status.model = Some(Arc::clone(&m));
        Runner::new(slot, m, &cfg.slot(slot))
    });
    match runner {
        Ok(r) => Some(r),
        Err(e) => {
            warnings.push(format!("{e}; using the built-in {slot} stage"));
            status.error = Some(e.to_string());
            None
        }
    }
}
