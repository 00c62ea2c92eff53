//! Models on the tract backend: parsed and run by `tract-onnx` itself, with
//! one optimised plan per input shape.
//!
//! `ort-tract` (the tract implementation of `ort`'s API, what DESIGN §3
//! names) optimises a model once for its declared, symbolic input dims and
//! runs that plan at every size. With the dims made concrete tract picks
//! its fast convolution kernels: the shipped re-shader runs ~4x faster
//! (`relight models --bench`, release, 2 cores: 156 → 40 ms at 256², 772 →
//! 168 ms at 512², 4.1 s → 0.86 s at 1024²), and a plan takes ~30 ms to build. So tract-backend
//! models are loaded here with `tract-onnx` itself (relight no longer links
//! `ort-tract`: it only gave a version string and pulled
//! tract-transformers into every build), and a plan is built the first time a shape is run; the
//! [`MAX_PLANS`] most recently used are kept. The symbolic plan, built at
//! load, is what checks the model (unsupported operators, shapes that do
//! not infer) and serves any shape whose concrete plan fails to build.
//!
//! Some models tract cannot analyse for symbolic sizes but runs at every
//! concrete one (a U-Net whose stride-2 convolutions pad symmetrically:
//! tract does not simplify `(32h-1)/2+1` to `16h` at the skip
//! concatenation; ONNX Runtime does not care). Such a model is accepted when
//! a plan for a probe shape builds, its dynamic dims set to [`PROBE_SIDE`]
//! (batch 1); its sizes are then planned one by one, and a size that cannot
//! be planned is a forward-pass error (the stage falls back to its built-in).

use std::sync::{Arc, Mutex};

use tract_onnx::pb;
use tract_onnx::prelude::*;

use super::session::TensorInfo;

/// Concrete-shape plans kept per model (the re-shader at its 256 px working
/// size meets at most 16 shapes: 8 short sides per orientation).
pub const MAX_PLANS: usize = 16;

/// The probe's spatial size for models tract cannot analyse symbolically:
/// 224 is a multiple of 32 (five stride-2 levels) and of 14 (ViT patches).
pub const PROBE_SIDE: usize = 224;

type Plan = Arc<TypedSimplePlan>;

/// A parsed model and its plans.
pub struct TractModel {
    model: InferenceModel,
    /// The plan for the declared, symbolic sizes; `None` when tract could
    /// only plan concrete sizes (the probe's).
    symbolic: Option<Plan>,
    /// Most recently used last.
    plans: Mutex<Vec<(Vec<usize>, Plan)>>,
}

/// A loaded model and the tensors its graph declares: inputs (initializers
/// excluded, as ONNX Runtime reports them) and outputs, in order.
#[derive(Debug)]
pub struct Loaded {
    /// The model, ready to run.
    pub model: TractModel,
    /// Declared inputs.
    pub inputs: Vec<TensorInfo>,
    /// Declared outputs.
    pub outputs: Vec<TensorInfo>,
}

impl std::fmt::Debug for TractModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let plans = self.plans.lock().map_or(0, |p| p.len());
        f.debug_struct("TractModel")
            .field("symbolic", &self.symbolic.is_some())
            .field("plans", &plans)
            .finish_non_exhaustive()
    }
}

/// Runs `f`, turning a panic inside tract into an error naming `what`.
fn guarded<T>(
    what: &str,
    f: impl FnOnce() -> std::result::Result<T, String>,
) -> std::result::Result<T, String> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(p) => {
            let why = p
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "no message".into());
            Err(format!(
                "tract failed while {what} ({why}); the model is malformed"
            ))
        }
    }
}

impl TractModel {
    /// Parses and checks an ONNX model. The error is tract's reason, for
    /// the caller to put in its message; a panic inside tract (it panics on
    /// some malformed graphs, found by fuzzing) is an error too.
    pub fn from_bytes(bytes: &[u8]) -> std::result::Result<Loaded, String> {
        guarded("loading the model", || Self::load(bytes))
    }

    fn load(bytes: &[u8]) -> std::result::Result<Loaded, String> {
        let onnx = tract_onnx::onnx();
        let proto = onnx
            .proto_model_for_read(&mut &bytes[..])
            .map_err(|e| format!("{e:#}"))?;
        let (inputs, outputs) = proto.graph.as_ref().map(declared).unwrap_or_default();
        let model = onnx
            .model_for_proto_model(&proto)
            .map_err(|e| format!("{e:#}"))?;
        let symbolic = model
            .clone()
            .into_optimized()
            .and_then(|m| m.into_runnable());
        let (symbolic, plans) = match symbolic {
            Ok(plan) => (Some(plan), Vec::new()),
            Err(e) => {
                let reason = format!("{e:#}");
                let Some(probe) = inputs.first().and_then(probe_shape) else {
                    return Err(reason);
                };
                let plan = concrete_plan(&model, &probe).map_err(|_| reason)?;
                (None, vec![(probe, plan)])
            }
        };
        let model = Self {
            model,
            symbolic,
            plans: Mutex::new(plans),
        };
        Ok(Loaded {
            model,
            inputs,
            outputs,
        })
    }

    /// Whether tract planned the model for symbolic sizes (else only per size).
    #[must_use]
    pub fn has_symbolic_plan(&self) -> bool {
        self.symbolic.is_some()
    }

    /// Plans currently kept (for tests).
    #[must_use]
    pub fn plan_count(&self) -> usize {
        self.plans.lock().map_or(0, |p| p.len())
    }

    /// One forward pass on input 0 (`f32`, `shape`), output 0 as
    /// `(shape, values)`; the error is tract's reason (a panic inside tract
    /// included).
    pub fn run(
        &self,
        data: &[f32],
        shape: &[usize],
    ) -> std::result::Result<(Vec<usize>, Vec<f32>), String> {
        guarded("running the model", || self.run_unguarded(data, shape))
    }

    fn run_unguarded(
        &self,
        data: &[f32],
        shape: &[usize],
    ) -> std::result::Result<(Vec<usize>, Vec<f32>), String> {
        let input = Tensor::from_shape(shape, data).map_err(|e| format!("{e:#}"))?;
        let plan = self.plan(shape)?;
        let mut out = plan
            .run(tvec![TValue::from(input)])
            .map_err(|e| format!("{e:#}"))?;
        if out.is_empty() {
            return Err("produced no output".into());
        }
        let t = out.swap_remove(0).into_tensor();
        let values = t
            .to_plain_array_view::<f32>()
            .map_err(|_| {
                format!(
                    "output 0 is {:?}, not a float32 tensor; the contract expects float32",
                    t.datum_type()
                )
            })?
            .iter()
            .copied()
            .collect();
        Ok((t.shape().to_vec(), values))
    }

    /// The plan for `shape`: a kept one, a new concrete one, or the symbolic
    /// plan when a concrete one cannot be built (kept too, so it is tried
    /// once); an error when neither exists.
    fn plan(&self, shape: &[usize]) -> std::result::Result<Plan, String> {
        if let Ok(mut plans) = self.plans.lock() {
            if let Some(i) = plans.iter().position(|(s, _)| s == shape) {
                let entry = plans.remove(i);
                let plan = entry.1.clone();
                plans.push(entry);
                return Ok(plan);
            }
        }
        // Built outside the lock: another thread may run a kept shape meanwhile.
        let plan = match (concrete_plan(&self.model, shape), &self.symbolic) {
            (Ok(plan), _) => plan,
            (Err(_), Some(symbolic)) => symbolic.clone(),
            (Err(e), None) => return Err(format!("tract cannot plan this size ({e})")),
        };
        if let Ok(mut plans) = self.plans.lock() {
            if !plans.iter().any(|(s, _)| s == shape) {
                if plans.len() >= MAX_PLANS {
                    plans.remove(0);
                }
                plans.push((shape.to_vec(), plan.clone()));
            }
        }
        Ok(plan)
    }
}

/// An optimised plan for input 0 at exactly `shape`.
fn concrete_plan(model: &InferenceModel, shape: &[usize]) -> std::result::Result<Plan, String> {
    model
        .clone()
        .with_input_fact(0, InferenceFact::dt_shape(f32::datum_type(), shape))
        .and_then(|m| m.into_optimized())
        .and_then(|m| m.into_runnable())
        .map_err(|e| format!("{e:#}"))
}

/// The probe shape for `input`: a dynamic first dim (batch) 1, other
/// dynamic dims [`PROBE_SIDE`]; `None` when the rank is unknown.
fn probe_shape(input: &TensorInfo) -> Option<Vec<usize>> {
    if input.shape.is_empty() {
        return None;
    }
    let dims = input.shape.iter().enumerate().map(|(i, &d)| match d {
        d if d >= 0 => d as usize,
        _ if i == 0 => 1,
        _ => PROBE_SIDE,
    });
    Some(dims.collect())
}

/// The graph's declared inputs (initializers excluded) and outputs.
fn declared(graph: &pb::GraphProto) -> (Vec<TensorInfo>, Vec<TensorInfo>) {
    let initializers: std::collections::HashSet<&str> =
        graph.initializer.iter().map(|t| t.name.as_str()).collect();
    let inputs = graph
        .input
        .iter()
        .filter(|v| !initializers.contains(v.name.as_str()))
        .map(tensor_info)
        .collect();
    let outputs = graph.output.iter().map(tensor_info).collect();
    (inputs, outputs)
}

fn tensor_info(v: &pb::ValueInfoProto) -> TensorInfo {
    use pb::tensor_shape_proto::dimension::Value as Dim;
    use pb::type_proto::Value as Type;
    let (element, shape) = match v.r#type.as_ref().and_then(|t| t.value.as_ref()) {
        Some(Type::TensorType(t)) => {
            let shape = t
                .shape
                .as_ref()
                .map(|s| {
                    s.dim
                        .iter()
                        .map(|d| match d.value {
                            Some(Dim::DimValue(n)) if n >= 0 => n,
                            _ => -1,
                        })
                        .collect()
                })
                .unwrap_or_default();
            (element_name(t.elem_type), shape)
        }
        _ => ("not a tensor".to_string(), Vec::new()),
    };
    TensorInfo {
        name: v.name.clone(),
        element,
        shape,
    }
}

/// ONNX `TensorProto.DataType` codes, named as [`TensorInfo::element`] names them.
fn element_name(code: i32) -> String {
    match code {
        1 => "float32".into(),
        2 => "uint8".into(),
        3 => "int8".into(),
        4 => "uint16".into(),
        5 => "int16".into(),
        6 => "int32".into(),
        7 => "int64".into(),
        8 => "string".into(),
        9 => "bool".into(),
        10 => "float16".into(),
        11 => "float64".into(),
        12 => "uint32".into(),
        13 => "uint64".into(),
        16 => "bfloat16".into(),
        other => format!("onnx type {other}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(name: &str) -> Loaded {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/fixtures/models")
            .join(name);
        let bytes = std::fs::read(&path).expect("fixture present");
        TractModel::from_bytes(&bytes).expect("fixture loads")
    }

    fn fixture(name: &str) -> TractModel {
        load(name).model
    }

    fn input(shape: &[usize]) -> Vec<f32> {
        let n: usize = shape.iter().product();
        (0..n)
            .map(|i| (i as f32 * 0.37).sin() * 0.5 + 0.5)
            .collect()
    }

    #[test]
    fn declares_the_graph_inputs_without_initializers() {
        let m = load("reshade_conv.onnx");
        assert_eq!(m.inputs.len(), 1, "weights are initializers, not inputs");
        let i = &m.inputs[0];
        assert_eq!((i.name.as_str(), i.element.as_str()), ("input", "float32"));
        assert_eq!(i.shape, vec![1, 9, -1, -1], "symbolic dims read as dynamic");
        assert_eq!(m.outputs[0].name, "inv_shading");
    }

    #[test]
    fn a_concrete_plan_computes_what_the_symbolic_plan_computes() {
        let m = fixture("reshade_conv.onnx");
        let shape = [1, 9, 64, 96];
        let data = input(&shape);
        let (out_shape, fast) = m.run(&data, &shape).expect("runs");
        assert_eq!(out_shape, vec![1, 1, 64, 96]);
        let t = Tensor::from_shape(&shape, &data).expect("tensor");
        let symbolic = m.symbolic.as_ref().expect("conv analyses symbolically");
        let slow = symbolic.run(tvec![TValue::from(t)]).expect("symbolic runs");
        let slow = slow[0].to_plain_array_view::<f32>().expect("f32");
        let worst = fast
            .iter()
            .zip(slow.iter())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(
            worst < 1e-5,
            "concrete and symbolic plans differ by {worst}"
        );
    }

    #[test]
    fn plans_are_kept_per_shape_and_the_least_recent_dropped() {
        let m = fixture("reshade_conv.onnx");
        let run = |h: usize| {
            let shape = [1, 9, 32 * h, 32];
            m.run(&input(&shape), &shape).expect("runs");
        };
        run(1);
        run(1);
        assert_eq!(m.plan_count(), 1, "a shape run twice is planned once");
        run(2);
        assert_eq!(m.plan_count(), 2);
        for h in 1..=MAX_PLANS + 2 {
            run(h);
        }
        assert_eq!(m.plan_count(), MAX_PLANS);
        let kept = m.plans.lock().expect("lock");
        assert_eq!(kept.last().map(|(s, _)| s[2]), Some(32 * (MAX_PLANS + 2)));
        assert!(
            !kept.iter().any(|(s, _)| s[2] == 32),
            "the least recently used shape was dropped"
        );
    }

    #[test]
    fn a_model_tract_cannot_analyse_symbolically_runs_per_size() {
        let m = fixture("reshade_skip_odd.onnx");
        assert!(
            !m.has_symbolic_plan(),
            "the fixture defeats symbolic analysis"
        );
        assert_eq!(m.plan_count(), 1, "the probe's plan is kept");
        for (h, w) in [(64, 96), (256, 192), (PROBE_SIDE, PROBE_SIDE)] {
            let shape = [1, 9, h, w];
            let (out_shape, out) = m.run(&input(&shape), &shape).expect("runs");
            assert_eq!(out_shape, vec![1, 1, h, w]);
            assert!(
                out.iter().all(|v| (0.0..=1.0).contains(v)),
                "sigmoid output"
            );
        }
        assert_eq!(m.plan_count(), 3, "the probe size reused its plan");
        let shape = [1, 9, 65, 64];
        let err = m
            .run(&input(&shape), &shape)
            .expect_err("odd height cannot concatenate");
        assert!(err.contains("cannot plan this size"), "{err}");
    }

    #[test]
    fn bytes_that_are_not_onnx_are_an_error() {
        let err = TractModel::from_bytes(b"not a model").expect_err("rejected");
        assert!(!err.is_empty());
        let err = TractModel::from_bytes(&[]).expect_err("empty rejected");
        assert!(!err.is_empty());
    }

    #[test]
    fn a_wrong_input_size_is_an_error_not_a_panic() {
        let m = fixture("reshade_conv.onnx");
        let shape = [1, 4, 32, 32];
        assert!(
            m.run(&input(&shape), &shape).is_err(),
            "9 channels expected"
        );
        assert!(
            m.run(&[0.0; 3], &[1, 9, 32, 32]).is_err(),
            "data shorter than shape"
        );
    }
}
