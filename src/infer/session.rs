//! One loaded ONNX model: its declared inputs and outputs, and a forward
//! pass on a single `f32` tensor.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use ort::session::builder::GraphOptimizationLevel;
use ort::session::Session;
use ort::value::{TensorElementType, TensorRef, ValueType};

use super::backend::{self, BackendKind};
use super::tract::TractModel;
use crate::error::{Error, Result};

/// Largest model file accepted (2 GiB, the protobuf limit of a single ONNX file).
pub const MAX_MODEL_BYTES: u64 = 2 << 30;

/// A tensor as the model declares it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TensorInfo {
    /// The tensor's name in the graph.
    pub name: String,
    /// Element type (`float32`, `int64`, ...; `not a tensor` for maps and sequences).
    pub element: String,
    /// Declared dimensions, `-1` where the dimension is dynamic (symbolic).
    pub shape: Vec<i64>,
}

impl TensorInfo {
    fn from_outlet(name: &str, dtype: &ValueType) -> Self {
        let (element, shape) = match dtype {
            ValueType::Tensor { ty, shape, .. } => (element_name(*ty), shape.to_vec()),
            _ => ("not a tensor".to_string(), Vec::new()),
        };
        Self {
            name: name.to_string(),
            element,
            shape,
        }
    }

    /// Whether the element type is `float32`.
    #[must_use]
    pub fn is_f32(&self) -> bool {
        self.element == "float32"
    }

    /// The dimensions as text, dynamic ones as `?`: `[1, 9, ?, ?]`.
    #[must_use]
    pub fn dims_text(&self) -> String {
        let d: Vec<String> = self
            .shape
            .iter()
            .map(|&v| if v < 0 { "?".into() } else { v.to_string() })
            .collect();
        format!("[{}]", d.join(", "))
    }
}

impl std::fmt::Display for TensorInfo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} {} {}", self.name, self.element, self.dims_text())
    }
}

fn element_name(ty: TensorElementType) -> String {
    match ty {
        TensorElementType::Float32 => "float32".into(),
        TensorElementType::Float16 => "float16".into(),
        TensorElementType::Float64 => "float64".into(),
        TensorElementType::Int64 => "int64".into(),
        TensorElementType::Int32 => "int32".into(),
        TensorElementType::Uint8 => "uint8".into(),
        other => format!("{other:?}").to_ascii_lowercase(),
    }
}

/// A model ready to run; clone the `Arc` holding it freely. ONNX Runtime
/// forward passes are serialised (its sessions are not safe to run
/// concurrently); tract ones are not.
#[derive(Debug)]
pub struct Model {
    source: PathBuf,
    engine: Engine,
    inputs: Vec<TensorInfo>,
    outputs: Vec<TensorInfo>,
    provider: &'static str,
}

/// What runs the model: an `ort` session on ONNX Runtime, or tract directly
/// (see [`super::tract`] for why not through `ort-tract`).
#[derive(Debug)]
enum Engine {
    Ort(Mutex<Session>),
    Tract(TractModel),
}

fn model_error(path: &Path, reason: impl Into<String>) -> Error {
    Error::Model {
        path: path.to_owned(),
        reason: reason.into(),
    }
}

impl Model {
    /// Reads and loads an `.onnx` file. Missing files, folders, empty,
    /// oversized, unreadable or unparsable files are [`Error::Model`] naming `path`.
    pub fn load(path: &Path) -> Result<Self> {
        let meta = std::fs::metadata(path).map_err(|e| {
            if e.kind() == std::io::ErrorKind::NotFound {
                model_error(path, "file not found")
            } else {
                model_error(path, format!("file cannot be read ({e})"))
            }
        })?;
        if meta.is_dir() {
            return Err(model_error(path, "path is a folder, not an .onnx file"));
        }
        if meta.len() == 0 {
            return Err(model_error(path, "file is empty"));
        }
        if meta.len() > MAX_MODEL_BYTES {
            return Err(model_error(
                path,
                format!("file is {} bytes, above the 2 GiB limit", meta.len()),
            ));
        }
        let bytes = std::fs::read(path)
            .map_err(|e| model_error(path, format!("file cannot be read ({e})")))?;
        Self::from_bytes(&bytes, path)
    }

    /// Loads a model from memory (e.g. an embedded built-in); `source` names
    /// it in messages.
    pub fn from_bytes(bytes: &[u8], source: &Path) -> Result<Self> {
        let (kind, env) = backend::started()?;
        let invalid = |e: &dyn std::fmt::Display| {
            model_error(
                source,
                format!("is not a valid ONNX model or uses unsupported operators ({e})"),
            )
        };
        let Some(env) = env.filter(|_| kind == BackendKind::OnnxRuntime) else {
            let loaded = TractModel::from_bytes(bytes).map_err(|e| invalid(&e))?;
            return Ok(Self {
                source: source.to_owned(),
                inputs: loaded.inputs,
                outputs: loaded.outputs,
                engine: Engine::Tract(loaded.model),
                provider: "CPU",
            });
        };
        let builder = Session::builder(env)
            .map_err(|e| model_error(source, format!("session cannot be created ({e})")))?;
        let builder = builder
            .with_optimization_level(GraphOptimizationLevel::Level3)
            .unwrap_or_else(|e| e.recover());
        // No spin-waiting after a run: each session has its own thread pool,
        // and on two cores its spinning threads took the time of the work
        // that follows a network (resizes, the next stage, the UI). Measured
        // with `--bench-open`: re-analysis 378-451 -> 251-272 ms, first edit
        // 846-890 -> 599-647 ms; a lone forward pass is 0-30% slower.
        let builder = builder
            .with_intra_op_spinning(false)
            .unwrap_or_else(|e| e.recover())
            .with_inter_op_spinning(false)
            .unwrap_or_else(|e| e.recover());
        let (mut builder, provider) = super::ep::register(builder);
        let session = builder.commit_from_memory(bytes).map_err(|e| invalid(&e))?;
        let inputs = session
            .inputs()
            .iter()
            .map(|o| TensorInfo::from_outlet(o.name(), o.dtype()))
            .collect();
        let outputs = session
            .outputs()
            .iter()
            .map(|o| TensorInfo::from_outlet(o.name(), o.dtype()))
            .collect();
        Ok(Self {
            source: source.to_owned(),
            engine: Engine::Ort(Mutex::new(session)),
            inputs,
            outputs,
            provider,
        })
    }

    /// The file (or built-in name) the model came from.
    #[must_use]
    pub fn source(&self) -> &Path {
        &self.source
    }

    /// Declared inputs, in order.
    #[must_use]
    pub fn inputs(&self) -> &[TensorInfo] {
        &self.inputs
    }

    /// Declared outputs, in order.
    #[must_use]
    pub fn outputs(&self) -> &[TensorInfo] {
        &self.outputs
    }

    /// Whether the model runs on tract with plans for concrete sizes only
    /// (tract could not analyse it for symbolic sizes; see [`super::tract`]).
    #[must_use]
    pub fn planned_per_size_only(&self) -> bool {
        matches!(&self.engine, Engine::Tract(m) if !m.has_symbolic_plan())
    }

    /// The execution provider the session runs on (`CPU`, `CUDA`, ...).
    #[must_use]
    pub fn provider(&self) -> &'static str {
        self.provider
    }

    /// One forward pass: `data` (row-major, `shape`) as input 0, output 0
    /// returned as `(shape, values)`. Errors name the model file; values are
    /// returned as produced (NaN checks belong to the adapters).
    pub fn run(&self, data: &[f32], shape: &[usize]) -> Result<(Vec<usize>, Vec<f32>)> {
        let err = |reason: String| model_error(&self.source, reason);
        if shape.iter().product::<usize>() != data.len() {
            return Err(err("input shape does not match its data".into()));
        }
        let Some(out_info) = self.outputs.first() else {
            return Err(err("declares no output".into()));
        };
        let failed = |e: String| {
            let d: Vec<String> = shape.iter().map(ToString::to_string).collect();
            err(format!(
                "forward pass failed on input [{}] ({e})",
                d.join(", ")
            ))
        };
        let (out_shape, values) = match &self.engine {
            Engine::Tract(model) => model.run(data, shape).map_err(failed)?,
            Engine::Ort(session) => {
                let mut session = session
                    .lock()
                    .map_err(|_| err("session is unusable after an earlier failure".into()))?;
                // ONNX Runtime (1.19 on) now and then fails one pass with
                // "GetElementType is not implemented" in a kernel
                // (microsoft/onnxruntime#22075, open); seen here in two of
                // some thirty `--bench-open` runs, on passes that succeed
                // when repeated. One retry before the failure reaches the
                // slot's fallback (the classical stage, with a warning).
                match Self::run_ort(&mut session, &out_info.name, data, shape) {
                    Ok(r) => r,
                    Err(first) => Self::run_ort(&mut session, &out_info.name, data, shape)
                        .map_err(|again| {
                            failed(if again == first {
                                first
                            } else {
                                format!("{first}; again: {again}")
                            })
                        })?,
                }
            }
        };
        if out_shape.iter().product::<usize>() != values.len() {
            return Err(err("output shape does not match its data".into()));
        }
        Ok((out_shape, values))
    }

    /// An ONNX Runtime forward pass; the error is the reason.
    fn run_ort(
        session: &mut Session,
        output: &str,
        data: &[f32],
        shape: &[usize],
    ) -> std::result::Result<(Vec<usize>, Vec<f32>), String> {
        let tensor = TensorRef::from_array_view((shape.to_vec(), data))
            .map_err(|e| format!("input tensor cannot be created ({e})"))?;
        let outputs = session
            .run(ort::inputs![tensor])
            .map_err(|e| e.to_string())?;
        let value = outputs
            .get(output)
            .ok_or_else(|| format!("produced no output '{output}'"))?;
        let (out_shape, values) = value.try_extract_tensor::<f32>().map_err(|e| {
            format!("output 0 is not a float32 tensor ({e}); the contract expects float32")
        })?;
        let out_shape: Vec<usize> = out_shape.iter().map(|&d| d.max(0) as usize).collect();
        Ok((out_shape, values.to_vec()))
    }
}
