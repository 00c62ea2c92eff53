//! Building the pipeline's [`Stages`] from the configuration: each slot
//! with a model (a configured file, or the network embedded for
//! `intrinsic`, `normals`, `depth`, `light` and `reshade`) gets its adapter wrapped in a [`Fallback`] to the
//! classical built-in; a file that cannot be loaded or breaks its contract
//! leaves the slot's default in place (the embedded network where one
//! ships, else the classical estimator) and a warning. Used by the CLI and
//! the editor alike.

use std::path::PathBuf;
use std::sync::Arc;

use super::adapters::albedo::OnnxHarmonizer;
use super::adapters::depth::{DepthNormals, OnnxDepth, DEFAULT_RELIEF};
use super::adapters::intrinsic::OnnxIntrinsic;
use super::adapters::light::OnnxLight;
use super::adapters::normals::{ObjectNormals, OnnxNormals};
use super::adapters::reshade::OnnxReshader;
use super::adapters::Runner;
use super::backend::{self, BackendChoice};
use super::builtin;
use super::config::{Config, ModelChoice, SlotConfig};
use super::fallback::{Fallback, Warnings};
use super::session::Model;
use super::slots::Slot;
use crate::depth::DepthEstimator;
use crate::harmonize::AlbedoHarmonizer;
use crate::intrinsic::IntrinsicEstimator;
use crate::light::LightEstimator;
use crate::normals::NormalsEstimator;
use crate::pipeline::Stages;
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
        || (builtin::NORMALS_ONNX.is_some() && cfg.choice(Slot::Normals) == ModelChoice::Builtin)
        || (builtin::INTRINSIC_ONNX.is_some()
            && cfg.choice(Slot::Intrinsic) == ModelChoice::Builtin)
        || (builtin::DEPTH_ONNX.is_some() && cfg.choice(Slot::Depth) == ModelChoice::Builtin)
        || (builtin::LIGHT_ONNX.is_some() && cfg.choice(Slot::Light) == ModelChoice::Builtin)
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

    // The embedded networks the configuration will use, loaded side by side
    // before binding: building a session is mostly single-threaded graph
    // work, and the editor's first analysis waits for them (four one after
    // another were most of the time to its first frame).
    let preloaded = std::cell::RefCell::new(if backend_ok {
        preload_builtins(cfg)
    } else {
        Vec::new()
    });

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
        bind(slot, Model::load(&path), &cfg.slot(slot), status, &warnings)
    };
    // Binds an embedded model (`name` for messages) with `slot_cfg` when the
    // backend runs. The slot's status describes it unless a configured file
    // already failed there (the status then keeps that file and its error).
    let embedded = |slot: Slot,
                    bytes: &[u8],
                    name: &str,
                    slot_cfg: &SlotConfig,
                    status: &mut SlotStatus|
     -> Option<Runner> {
        let name = PathBuf::from(name);
        let mut scratch = status.clone();
        let status = if status.model_source.is_some() {
            &mut scratch
        } else {
            status
        };
        status.model_source = Some(name.clone());
        if !backend_ok {
            return None;
        }
        let early = {
            let mut p = preloaded.borrow_mut();
            p.iter()
                .position(|(s, _)| *s == slot)
                .map(|i| p.swap_remove(i).1)
        };
        let model = early.unwrap_or_else(|| Model::from_bytes(bytes, &name));
        bind(slot, model, slot_cfg, status, &warnings)
    };

    // Intrinsic: the configured file, else (absent or failed to load, and
    // not `classical`) the embedded network with its own fixed settings
    // (only `tile` and `overlap` honoured, as for normals), else the
    // classical Retinex, which is also the fallback when the network fails.
    let user_intrinsic = cfg.slot(Slot::Intrinsic);
    let mut intrinsic = load(Slot::Intrinsic, &mut slots[Slot::Intrinsic.index()])
        .map(|r| (r, user_intrinsic.clone()));
    if intrinsic.is_none() && cfg.choice(Slot::Intrinsic) != ModelChoice::Passthrough {
        if let Some(bytes) = builtin::INTRINSIC_ONNX {
            let own = SlotConfig {
                size: Some(builtin::INTRINSIC_SIZE),
                tile: user_intrinsic.tile,
                overlap: user_intrinsic.overlap,
                ..SlotConfig::default()
            };
            intrinsic = embedded(
                Slot::Intrinsic,
                bytes,
                builtin::INTRINSIC_NAME,
                &own,
                &mut slots[Slot::Intrinsic.index()],
            )
            .map(|r| (r, own));
        }
    }
    if let Some((r, slot_cfg)) = intrinsic {
        let m: Arc<dyn IntrinsicEstimator> = Arc::new(OnnxIntrinsic::new(r, &slot_cfg));
        stages.intrinsic = Arc::new(Fallback::new(
            m,
            Arc::clone(&builtins.intrinsic),
            "intrinsic",
            warnings.clone(),
        ));
    }
    // Depth: the configured file, else (absent or failed to load, and not
    // `classical`) the embedded network with its own settings (only `tile`
    // and `overlap` honoured), else the depth integrated from the normals,
    // which is also the fallback. Only a configured file feeds
    // `normals_from_depth` (below): the built-in normals net is better than
    // normals differentiated from its own depth.
    let user_depth = cfg.slot(Slot::Depth);
    let depth_model = load(Slot::Depth, &mut slots[Slot::Depth.index()])
        .map(|r| Arc::new(OnnxDepth::new(r, &user_depth)));
    let mut depth_stage = depth_model.clone();
    if depth_stage.is_none() && cfg.choice(Slot::Depth) != ModelChoice::Passthrough {
        if let Some(bytes) = builtin::DEPTH_ONNX {
            let own = SlotConfig {
                size: Some(builtin::DEPTH_SIZE),
                tile: user_depth.tile,
                overlap: user_depth.overlap,
                ..SlotConfig::default()
            };
            depth_stage = embedded(
                Slot::Depth,
                bytes,
                builtin::DEPTH_NAME,
                &own,
                &mut slots[Slot::Depth.index()],
            )
            .map(|r| Arc::new(OnnxDepth::new(r, &own)));
        }
    }
    if let Some(d) = &depth_stage {
        let m: Arc<dyn DepthEstimator> = Arc::clone(d) as Arc<dyn DepthEstimator>;
        stages.depth = Arc::new(Fallback::new(
            m,
            Arc::clone(&builtins.depth),
            "depth",
            warnings.clone(),
        ));
    }
    // Normals: the configured file; else, with no file and not `classical`,
    // normals from the configured depth model when asked
    // (`normals_from_depth`); else (also when the file failed, as for
    // reshade) the embedded network for the object with the classical
    // layout prior for the scene ([`ObjectNormals`]: why there); else the
    // classical estimator. The
    // embedded network runs with its own fixed settings (sRGB in, relight
    // axes, signed, its working size): the slot's `convention`, `normalize`,
    // `size`... describe the user's model, not this one; only `tile` and
    // `overlap` apply.
    let choice = cfg.choice(Slot::Normals);
    let user_cfg = cfg.slot(Slot::Normals);
    let dc = cfg.slot(Slot::Depth);
    let mut normals_model: Option<Arc<dyn NormalsEstimator>> =
        load(Slot::Normals, &mut slots[Slot::Normals.index()]).map(|r| {
            let mirror = user_cfg.mirror.unwrap_or(false);
            Arc::new(OnnxNormals::new(r, &user_cfg).with_mirror_average(mirror))
                as Arc<dyn NormalsEstimator>
        });
    if normals_model.is_none()
        && choice == ModelChoice::Builtin
        && dc.normals_from_depth == Some(true)
    {
        if let Some(d) = &depth_model {
            normals_model = Some(Arc::new(DepthNormals::new(
                Arc::clone(d),
                dc.relief.unwrap_or(DEFAULT_RELIEF),
            )));
        }
    }
    if normals_model.is_none() && choice != ModelChoice::Passthrough {
        if let Some(bytes) = builtin::NORMALS_ONNX {
            let own = SlotConfig {
                size: Some(builtin::NORMALS_SIZE),
                tile: user_cfg.tile,
                overlap: user_cfg.overlap,
                ..SlotConfig::default()
            };
            normals_model = embedded(
                Slot::Normals,
                bytes,
                builtin::NORMALS_NAME,
                &own,
                &mut slots[Slot::Normals.index()],
            )
            .map(|r| {
                Arc::new(ObjectNormals::new(
                    Arc::new(
                        OnnxNormals::new(r, &own)
                            .with_mirror_average(user_cfg.mirror.unwrap_or(true)),
                    ),
                    Arc::clone(&builtins.normals),
                    "classical wall/floor layout prior",
                )) as Arc<dyn NormalsEstimator>
            });
        }
    }
    if let Some(m) = normals_model {
        stages.normals = Arc::new(Fallback::new(
            m,
            Arc::clone(&builtins.normals),
            "normals",
            warnings.clone(),
        ));
    }
    if let Some(r) = load(Slot::Albedo, &mut slots[Slot::Albedo.index()]) {
        let m: Arc<dyn AlbedoHarmonizer> = Arc::new(OnnxHarmonizer::new(r));
        stages.albedo = Arc::new(Fallback::new(
            m,
            Arc::clone(&builtins.albedo),
            "albedo",
            warnings.clone(),
        ));
    }
    // Light: the configured file, else (absent or failed to load, and
    // `builtin` asked for, or no path: LIGHT_BY_DEFAULT) the embedded
    // network at its own working size, else the classical fit, which is also
    // the fallback when the network fails.
    let mut light = load(Slot::Light, &mut slots[Slot::Light.index()]);
    if light.is_none() && cfg.choice(Slot::Light) != ModelChoice::Passthrough {
        if let Some(bytes) = builtin::LIGHT_ONNX {
            let own = SlotConfig {
                size: Some(builtin::LIGHT_SIZE),
                ..SlotConfig::default()
            };
            light = embedded(
                Slot::Light,
                bytes,
                builtin::LIGHT_NAME,
                &own,
                &mut slots[Slot::Light.index()],
            );
        }
    }
    if let Some(r) = light {
        let m: Arc<dyn LightEstimator> = Arc::new(OnnxLight::new(r));
        stages.light = Arc::new(Fallback::new(
            m,
            Arc::clone(&builtins.light),
            "light",
            warnings.clone(),
        ));
    }
    // Re-shading: the configured file, else (when it is absent or failed to
    // load, and not `none`) the embedded network, else the pass-through.
    let mut reshade = load(Slot::Reshade, &mut slots[Slot::Reshade.index()]);
    if reshade.is_none() && cfg.choice(Slot::Reshade) != ModelChoice::Passthrough {
        if let Some(bytes) = builtin::RESHADE_ONNX {
            reshade = embedded(
                Slot::Reshade,
                bytes,
                builtin::RESHADE_NAME,
                &cfg.slot(Slot::Reshade),
                &mut slots[Slot::Reshade.index()],
            );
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
            Slot::Light => stages.light.name(),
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

/// The embedded networks of the slots that `cfg` leaves on their built-in
/// (no file configured), each loaded on its own thread.
fn preload_builtins(cfg: &Config) -> Vec<(Slot, crate::Result<Model>)> {
    let wanted: Vec<(Slot, &'static [u8], &'static str)> = [
        (
            Slot::Intrinsic,
            builtin::INTRINSIC_ONNX,
            builtin::INTRINSIC_NAME,
        ),
        (Slot::Normals, builtin::NORMALS_ONNX, builtin::NORMALS_NAME),
        (Slot::Depth, builtin::DEPTH_ONNX, builtin::DEPTH_NAME),
        (Slot::Light, builtin::LIGHT_ONNX, builtin::LIGHT_NAME),
        (Slot::Reshade, builtin::RESHADE_ONNX, builtin::RESHADE_NAME),
    ]
    .into_iter()
    .filter(|(slot, _, _)| cfg.choice(*slot) == ModelChoice::Builtin)
    .filter_map(|(slot, bytes, name)| Some((slot, bytes?, name)))
    .collect();
    std::thread::scope(|scope| {
        let handles: Vec<_> = wanted
            .into_iter()
            .map(|(slot, bytes, name)| {
                let handle = std::thread::Builder::new()
                    // ONNX Runtime's pool threads for the session take this name.
                    .name(format!("relight: ort {slot}"))
                    .spawn_scoped(scope, move || {
                        Model::from_bytes(bytes, &PathBuf::from(name))
                    });
                (slot, handle)
            })
            .collect();
        handles
            .into_iter()
            .filter_map(|(slot, handle)| {
                // A thread that could not start or panicked: the slot loads
                // (and reports its error) the ordinary way.
                let model = handle.ok()?.join().ok()?;
                Some((slot, model))
            })
            .collect()
    })
}

/// Checks a loaded (or failed) model against `slot`'s contract; records the
/// model and any error in `status`, and a warning when it cannot be used.
fn bind(
    slot: Slot,
    model: crate::Result<Model>,
    slot_cfg: &SlotConfig,
    status: &mut SlotStatus,
    warnings: &Warnings,
) -> Option<Runner> {
    let runner = model.and_then(|m| {
        let m = Arc::new(m);
        status.model = Some(Arc::clone(&m));
        Runner::new(slot, m, slot_cfg)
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
